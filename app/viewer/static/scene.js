// What the service says about the input: the scene (cameras, tensors, epipoles, check,
// estimate) and the answers to what the user placed (epipolar lines, transfers).
// Every geometric quantity comes from a route; the page only evaluates the service's F on a
// clicked point (l = F m).

import { post, Problem } from "./api.js";

export const VIEWS = [1, 2, 3];
export const others = (view) => VIEWS.filter((v) => v !== view);
// The tensor of view i relates (i, j, k) in cyclic order: the one whose k (points) or
// whose i (lines) is the view that receives the transfer.
const next = (view) => (view % 3) + 1;
const apply = (F, m) => F.map((row) => row[0] * m[0] + row[1] * m[1] + row[2] * m[2]);

function shapeOf(x) {
  const dims = [];
  for (let v = x; Array.isArray(v); v = v[0]) dims.push(v.length);
  return dims.join("x");
}

function rowsOfSix(text) {
  const rows = text.trim().split(/\n+/).map((line) => line.trim().split(/[\s,;]+/).map(Number));
  if (!rows.length || rows.some((r) => r.length !== 6 || r.some((v) => !Number.isFinite(v)))) {
    return null;
  }
  return rows.map((r) => [[r[0], r[1]], [r[2], r[3]], [r[4], r[5]]]);
}

// What the text holds: {kind: "cameras" | "tensor" | "estimate", body, sizes}.
export function readInput(text) {
  let data;
  try {
    data = JSON.parse(text);
  } catch (error) {
    const points = rowsOfSix(text);
    if (!points) {
      throw new Problem({
        title: "The input is not JSON",
        detail: `${error.message}. Paste JSON, or rows of six numbers x1 y1 x2 y2 x3 y3.`,
      }, "the page");
    }
    data = { points };
  }
  if (Array.isArray(data)) {
    const shape = shapeOf(data);
    if (shape.startsWith("3x3x4")) data = { cameras: data };
    else if (shape.startsWith("3x3x3")) data = { tensor: data };
    else data = { points: data };
  }
  if (data === null || typeof data !== "object") {
    throw new Problem({ title: "Nothing to show", detail: "The input is not an object or an array." },
      "the page");
  }
  const { sizes, ...body } = data;
  const isSize = (wh) => Array.isArray(wh) && wh.length === 2
    && wh.every((v) => Number.isFinite(v) && v > 0);
  if (sizes !== undefined && !(Array.isArray(sizes) && sizes.length === 3 && sizes.every(isSize))) {
    throw new Problem({ title: "Sizes are three [width, height] pairs",
      detail: `"sizes" must be [[w1, h1], [w2, h2], [w3, h3]] with positive numbers; it is ${
        JSON.stringify(sizes)}.` }, "the page");
  }
  const kind = "cameras" in body ? "cameras" : "tensor" in body ? "tensor" : "estimate";
  return { kind, body, sizes: sizes ?? null };
}

// The tolerance field: a number (its range is the service's to check).
export function readTolerance(text) {
  const tolerance = Number(text.trim() || "1e-8");
  if (!Number.isFinite(tolerance)) {
    throw new Problem({ title: "The tolerance is not a number",
      detail: `"${text}" is not a number; write one such as 1e-8.` }, "the page");
  }
  return tolerance;
}

// The scene of an input (readInput), with the check at `tolerance`.
export async function computeScene({ kind, body, sizes }, tolerance) {
  const notes = [];            // [what it concerns, diagnostics]
  let cameras, tensor, check, estimate = null;
  if (kind === "cameras") {
    cameras = body.cameras;
  } else if (kind === "tensor") {
    const decomposed = await post("/v1/trifocal/decompose", { tensor: body.tensor });
    notes.push(["decompose (the cameras drawn are the tensor's canonical ones)",
      decomposed.diagnostics]);
    cameras = decomposed.cameras;
    tensor = body.tensor;
  } else {
    estimate = await post("/v1/trifocal/estimate", body);
    cameras = estimate.cameras;
  }
  // The tensors of views 1, 2 and 3 (for transfers into any view) and the six epipoles.
  const threeViews = await Promise.all(VIEWS.map(
    (view) => post("/v1/trifocal/from-cameras", { cameras, view })));
  notes.push(["the cameras (trifocal/from-cameras)", threeViews[0].diagnostics]);
  const tensors = { 1: tensor ?? estimate?.tensor ?? threeViews[0].tensor,
    2: threeViews[1].tensor, 3: threeViews[2].tensor };
  check = await post("/v1/trifocal/check", { tensor: tensors[1], tolerance });
  const transferred = estimate && body.points?.length ? await transferEach(body.points, tensors)
    : null;
  return { kind, body, sizes, cameras, tensors, epipoles: threeViews[0].epipoles, check,
    estimate, transferred, tolerance, notes, fundamentals: new Map() };
}

// Each point triplet's residual vectors: in each view k, from the observed point to the
// transfer of its two other points through the estimate's tensors (trifocal/transfer/points).
async function transferEach(points, tensors) {
  const answers = await Promise.all(VIEWS.map((k) => {
    const i = next(k), j = next(i);
    return post("/v1/trifocal/transfer/points", { tensor: tensors[i],
      points_i: points.map((p) => [...p[i - 1], 1]), points_j: points.map((p) => [...p[j - 1], 1]) });
  }));
  return Object.fromEntries(answers.map((answer, n) => [VIEWS[n], answer]));
}

// F_ab of the pair (P_a, P_b), asked once per scene.
async function fundamental(scene, a, b) {
  const key = `${a}${b}`;
  if (!scene.fundamentals.has(key)) {
    const answer = await post("/v1/fundamental/from-cameras",
      { cameras: [scene.cameras[a - 1], scene.cameras[b - 1]] });
    scene.fundamentals.set(key, answer.F);
  }
  return scene.fundamentals.get(key);
}

async function pointResults(scene, points) {
  const epipolar = [];
  for (const [index, p] of points.entries()) {
    for (const b of others(p.view)) {
      const F = await fundamental(scene, p.view, b);
      epipolar.push({ index, from: p.view, view: b, line: apply(F, [...p.at, 1]) });
    }
  }
  const transfers = [];
  if (points.length === 2) {
    const views = points.map((p) => p.view);
    const k = others(views[0]).find((v) => v !== views[1]);
    const i = next(k), j = next(i);
    const at = (v) => [...points.find((p) => p.view === v).at, 1];
    const answer = await post("/v1/trifocal/transfer/points",
      { tensor: scene.tensors[i], points_i: [at(i)], points_j: [at(j)] });
    transfers.push({ route: "trifocal/transfer/points", view: k, point: answer.points_k[0],
      code: answer.degeneracies[0], diagnostics: answer.diagnostics });
    if (k === 3) {
      const epi = await post("/v1/epipolar/transfer",
        { cameras: scene.cameras, points_1: [at(1)], points_2: [at(2)] });
      transfers.push({ route: "epipolar/transfer", view: 3, point: epi.points_3[0],
        code: epi.degeneracies[0], diagnostics: epi.diagnostics });
    }
  }
  return { epipolar, transfers };
}

async function lineResults(scene, lines) {
  if (lines.length !== 2) return [];
  const views = lines.map((l) => l.view);
  const i = others(views[0]).find((v) => v !== views[1]);
  const line = (v) => lines.find((l) => l.view === v).line;
  const answer = await post("/v1/trifocal/transfer/lines",
    { tensor: scene.tensors[i], lines_j: [line(next(i))], lines_k: [line(next(next(i)))] });
  return [{ route: "trifocal/transfer/lines", view: i, line: answer.lines_i[0],
    code: answer.degeneracies[0], diagnostics: answer.diagnostics }];
}

// What the service answers for the points and lines placed: {epipolar, transfers}.
export async function pickResults(scene, picks) {
  const points = await pointResults(scene, picks.points);
  const lines = await lineResults(scene, picks.lines);
  return { epipolar: points.epipolar, transfers: [...points.transfers, ...lines] };
}
