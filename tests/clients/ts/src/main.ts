// Demo of openapi-fetch over the types that openapi-typescript generates from openapi.json.
//
// Generate src/trifocal.d.ts and compile as tests/clients/README-section.md shows, then run from
// a folder holding cases.json, with the service in TRIFOCAL_URL and its key in TRIFOCAL_API_KEY.
// Prints, as its last line, the typed answer to each case.
import { readFileSync } from "node:fs";
import createClient from "openapi-fetch";
import type { components, paths } from "./trifocal.js";

type Schemas = components["schemas"];

// What the generated types must say, checked by tsc: doubles are plain numbers, and an undefined
// transfer item is null (so strict code has to handle it before using the line).
type Assert<T extends true> = T;
type LineItem = Schemas["LineTransferResponse"]["lines_i"][number];
export type NullableItems = Assert<null extends LineItem ? true : false>;
export type ItemsAreNumbers = Assert<LineItem extends number[] | null ? true : false>;
type Distance = Schemas["TensorCheckResponse"]["distance"];
export type DistanceIsNumber = Assert<Distance extends number ? true : false>;
type View = Schemas["TensorFromCamerasResponse"]["views"][number];
export type ViewsAreEnums = Assert<View extends 1 | 2 | 3 ? true : false>;
// A field with a default is optional in a request (openapi-typescript --default-non-nullable
// false: by default it would make `tolerance` and `view` required).
type Tolerance = Schemas["TensorCheckRequest"]["tolerance"];
export type DefaultsAreOptional = Assert<undefined extends Tolerance ? true : false>;

interface Cases {
  from_cameras: Schemas["TrifocalFromCamerasRequest"];
  check: Schemas["TensorCheckRequest"];
  transfer_lines: Schemas["LineTransferRequest"];
  invalid_from_cameras: Schemas["TrifocalFromCamerasRequest"];
}

function env(name: string): string {
  const value = process.env[name];
  if (value === undefined) throw new Error(`${name} is not set`);
  return value;
}

async function checkTensor(baseUrl: string, apiKey: string, tensor: number[][][]) {
  // README excerpt begin
  const client = createClient<paths, `application/${string}json`>({ baseUrl, headers: { Authorization: `Bearer ${apiKey}` } });
  const { data, error } = await client.POST("/v1/trifocal/check", { body: { tensor } });
  if (error) throw new Error(`${error.status} ${error.code}: ${error.detail}`);
  console.log(data.is_trifocal, data.distance, data.nearest.tensor[0]?.[0]?.[0]);
  // README excerpt end
  return data;
}

async function main(): Promise<void> {
  const cases = JSON.parse(readFileSync("cases.json", "utf8")) as Cases;
  const baseUrl = env("TRIFOCAL_URL");
  const apiKey = env("TRIFOCAL_API_KEY");
  const client = createClient<paths, `application/${string}json`>({ baseUrl, headers: { Authorization: `Bearer ${apiKey}` } });
  const out: Record<string, unknown> = {};

  const cameras = await client.POST("/v1/trifocal/from-cameras", { body: cases.from_cameras });
  if (cameras.error) throw new Error(`from-cameras: ${cameras.error.detail}`);
  const views: (1 | 2 | 3)[] = cameras.data.views;
  if (views.length !== 3) throw new Error("views is not [i, j, k]");
  out.from_cameras = cameras.data;

  out.check = await checkTensor(baseUrl, apiKey, cases.check.tensor);

  const lines = await client.POST("/v1/trifocal/transfer/lines", { body: cases.transfer_lines });
  if (lines.error) throw new Error(`transfer/lines: ${lines.error.detail}`);
  // Each item is number[] | null: strict mode makes us handle null before reading a coordinate.
  const firstCoordinates = lines.data.lines_i.map((line) => (line === null ? null : line[0]));
  if (!firstCoordinates.includes(null)) throw new Error("expected an undefined transfer");
  out.transfer_lines = lines.data;

  const invalid = await client.POST("/v1/trifocal/from-cameras", {
    body: cases.invalid_from_cameras,
  });
  if (invalid.error === undefined) throw new Error("a rank-deficient camera was accepted");
  // The 422 comes back as the typed Problem of the spec.
  const problem: Schemas["Problem"] = invalid.error;
  out.invalid_from_cameras = { status: invalid.response.status, problem };

  console.log(JSON.stringify(out));
}

await main();
