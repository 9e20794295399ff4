// The viewer: reads the input, asks the service for the geometry, draws it.
// Every geometric quantity shown comes from a route of the service; the page only evaluates
// the service's F on a clicked point (l = F m) and joins two clicked pixels into a line.

import { post, Problem, setKey } from "./api.js";
import { affine, borderPoint, clipLine, fmt, h, s, ViewTransform } from "./draw.js";

const VIEWS = [1, 2, 3];
const FAMILIES = ["rank", "epipolar", "vertical", "row", "column", "extended_rank"];
const PICK_COLOURS = ["#c2185b", "#1565c0"];
const $ = (id) => document.getElementById(id);

const README_CAMERAS = {
  cameras: [
    [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0]],
    [[1, 0, 0, 1], [0, 1, 0, 1], [0, 0, 1, 0]],
    [[1, 0, 0, 0], [0, 1, 0, 1], [0, 0, 1, 1]],
  ],
};
const PROP27_TENSOR = {
  tensor: [[[0, 0, 0], [1, 1, 0], [1, 0, 1]], [[-1, -1, 0], [0, 0, 0], [0, 1, 0]],
    [[1, 0, 1], [0, 1, 0], [0, 0, 0]]],
};

// scene: what the input gave and the service computed; picks: what the user placed.
let scene = null;
let picks = { points: [], lines: [] };

// ---------------------------------------------------------------------------- the input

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
  const kind = "cameras" in body ? "cameras" : "tensor" in body ? "tensor" : "estimate";
  return { kind, body, sizes: Array.isArray(sizes) ? sizes : null };
}

// ---------------------------------------------------------------------------- the service

async function computeScene({ kind, body, sizes }) {
  const tolerance = Number($("tolerance").value) || 1e-8;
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

async function fundamental(a, b) {
  const key = `${a}${b}`;
  if (!scene.fundamentals.has(key)) {
    const answer = await post("/v1/fundamental/from-cameras",
      { cameras: [scene.cameras[a - 1], scene.cameras[b - 1]] });
    scene.fundamentals.set(key, answer.F);
  }
  return scene.fundamentals.get(key);
}

const apply = (F, m) => F.map((row) => row[0] * m[0] + row[1] * m[1] + row[2] * m[2]);
const others = (view) => VIEWS.filter((v) => v !== view);
// The tensor of view i relates (i, j, k) in cyclic order: the one whose k (points) or
// whose i (lines) is the view that receives the transfer.
const next = (view) => (view % 3) + 1;

async function pointResults(points) {
  const epipolar = [];
  for (const [index, p] of points.entries()) {
    for (const b of others(p.view)) {
      const F = await fundamental(p.view, b);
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

async function lineResults(lines) {
  if (lines.length !== 2) return [];
  const views = lines.map((l) => l.view);
  const i = others(views[0]).find((v) => v !== views[1]);
  const line = (v) => lines.find((l) => l.view === v).line;
  const answer = await post("/v1/trifocal/transfer/lines",
    { tensor: scene.tensors[i], lines_j: [line(next(i))], lines_k: [line(next(next(i)))] });
  return [{ route: "trifocal/transfer/lines", view: i, line: answer.lines_i[0],
    code: answer.degeneracies[0], diagnostics: answer.diagnostics }];
}

// ---------------------------------------------------------------------------- drawing

// The frame of a view: the image (sizes), else the extent of the data (an estimate's
// correspondences), else a square about the origin that holds the view's finite epipoles.
function frameOf(view) {
  const size = scene.sizes?.[view - 1];
  if (size) return [0, 0, size[0], size[1]];
  const body = scene.body;
  const seen = scene.kind !== "estimate" ? [] : [
    ...(body.points ?? []).map((p) => p[view - 1]),
    ...(body.segments ?? []).flatMap((seg) => [seg[view - 1].slice(0, 2), seg[view - 1].slice(2)]),
  ];
  if (seen.length) {
    const xs = seen.map((p) => p[0]), ys = seen.map((p) => p[1]);
    const [x0, x1, y0, y1] = [Math.min(...xs), Math.max(...xs), Math.min(...ys), Math.max(...ys)];
    const margin = 0.05 * Math.max(x1 - x0, y1 - y0, 1);
    return [x0 - margin, y0 - margin, x1 + margin, y1 + margin];
  }
  const epipoles = others(view).map((b) => affine(scene.epipoles[`${view}${b}`]))
    .filter((e) => e && Math.hypot(...e) < 1e6);
  const half = 1.3 * Math.max(1, ...epipoles.flat().map(Math.abs));
  return [-half, -half, half, half];
}

function note(text, cls = "") { return h("li", { class: cls }, text); }

function diagnosticNotes(what, diagnostics) {
  const items = [];
  for (const d of diagnostics?.degeneracies ?? []) {
    items.push(h("li", { class: "degeneracy", "data-code": d.code },
      h("b", {}, `${what}: ${d.name}`), ` (${d.code}) — ${d.detail}`));
  }
  for (const w of diagnostics?.warnings ?? []) items.push(note(`${what}: ${w}`, "warning"));
  return items;
}

function drawEpipoles(view, t, layer, notes) {
  const labels = [];            // where labels went: two epipoles may share a place
  const place = (x, y) => {
    while (labels.some(([u, v]) => Math.abs(u - x) < 24 && Math.abs(v - y) < 12)) y += 13;
    labels.push([x, y]);
    return { x, y };
  };
  for (const b of others(view)) {
    const name = `${view}${b}`;
    const e = scene.epipoles[name];
    const at = affine(e);
    const label = `e${name}`;
    if (at && t.inside(at)) {
      const [cx, cy] = t.toScreen(at);
      layer.append(s("circle", { class: "epipole", "data-name": name, cx, cy, r: 5 },
        s("title", {}, `${label}, the image of centre ${b}: ${fmt(at)}`)),
        s("text", { class: "label", ...place(cx + 7, cy - 7) }, label));
      continue;
    }
    // Outside the frame or at infinity: an arrow on the border, pointing to it.
    const centre = [(t.frame[0] + t.frame[2]) / 2, (t.frame[1] + t.frame[3]) / 2];
    const dir = at ? [at[0] - centre[0], at[1] - centre[1]] : [e[0], e[1]];
    const [u, v] = t.toScreen(borderPoint(dir, t.frame, 0));
    const angle = Math.atan2(dir[1], dir[0]) * 180 / Math.PI;
    layer.append(s("g", { class: `epipole ${at ? "outside" : "at-infinity"}`, "data-name": name,
      "data-direction": `${dir[0]},${dir[1]}`, transform: `translate(${u},${v}) rotate(${angle})` },
    s("path", { d: "M 0 0 L -12 -6 L -12 6 Z" }),
    s("title", {}, at ? `${label} at ${fmt(at)}` : `${label} at infinity`)));
    layer.append(s("text", { class: "label", ...place(Math.min(Math.max(u - 10, 4), t.width - 40),
      Math.min(Math.max(v + (v < 20 ? 18 : -8), 12), t.height - 4)) }, label));
    notes.append(note(at ? `${label} (the image of centre ${b}) lies outside the frame, at ${fmt(at)}`
      : `${label} (the image of centre ${b}) is at infinity, in the direction ${fmt([e[0], e[1]])}`,
    "epipole-note"));
  }
}

function drawCorrespondences(view, t, layer) {
  const est = scene.estimate;
  if (!est) return;
  const body = scene.body;
  (body.points ?? []).forEach((p, index) => {
    const inlier = est.inliers?.points?.[index] ?? true;
    const [cx, cy] = t.toScreen(p[view - 1]);
    const to = scene.transferred?.[view].points_k[index];
    if (to && affine(to)) {
      const [x2, y2] = t.toScreen(affine(to));
      layer.append(s("line", { class: "residual-vector", "data-index": index, x1: cx, y1: cy, x2, y2 }));
    }
    layer.append(s("circle", { class: `corr ${inlier ? "inlier" : "outlier"}`, "data-index": index,
      "data-inlier": inlier, cx, cy, r: 3 },
    s("title", {}, `point ${index}: residual ${fmt(est.residuals?.points?.[index])} px`)));
  });
  (body.segments ?? []).forEach((seg, index) => {
    const inlier = est.inliers?.lines?.[index] ?? true;
    const [x1, y1] = t.toScreen(seg[view - 1].slice(0, 2));
    const [x2, y2] = t.toScreen(seg[view - 1].slice(2));
    layer.append(s("line", { class: `corr-line ${inlier ? "inlier" : "outlier"}`, "data-index": index,
      "data-inlier": inlier, x1, y1, x2, y2 },
    s("title", {}, `segment ${index}: residual ${fmt(est.residuals?.lines?.[index])} px`)));
  });
}

function drawLine(layer, t, line, attrs) {
  const ends = clipLine(line, t.frame);
  if (!ends) return false;
  const [[x1, y1], [x2, y2]] = ends.map((p) => t.toScreen(p));
  layer.append(s("line", { ...attrs, x1, y1, x2, y2, "data-line": line.join(",") }));
  return true;
}

function renderViews() {
  const box = $("views");
  box.replaceChildren();
  scene.transforms = {};
  for (const view of VIEWS) {
    const t = new ViewTransform(frameOf(view), 400, 420);
    scene.transforms[view] = t;
    const [fx0, fy0] = t.toScreen(t.frame.slice(0, 2));
    const [fx1, fy1] = t.toScreen(t.frame.slice(2));
    const svg = s("svg", { class: "view", "data-view": view, width: t.width, height: t.height,
      viewBox: `0 0 ${t.width} ${t.height}`, "data-x0": t.x0, "data-y0": t.y0,
      "data-scale": t.scale, role: "img", "aria-label": `view ${view}` },
    s("rect", { class: "frame", x: fx0, y: fy0, width: fx1 - fx0, height: fy1 - fy0 }),
    s("text", { class: "corner", x: fx0, y: fy0 - 3 }, fmt(t.frame.slice(0, 2), 3)),
    s("text", { class: "corner end", x: fx1, y: fy1 + 11 }, fmt(t.frame.slice(2), 3)),
    s("g", { class: "data" }), s("g", { class: "epipoles" }), s("g", { class: "picks" }));
    const notes = h("ul", { class: "notes scene-notes" });
    drawCorrespondences(view, t, svg.querySelector(".data"));
    drawEpipoles(view, t, svg.querySelector(".epipoles"), notes);
    listen(svg, view, t);
    box.append(h("figure", { class: "view-box" }, h("figcaption", {}, `View ${view}`), svg, notes,
      h("ul", { class: "notes pick-notes", "data-view": view })));
  }
}

function renderPicks(results) {
  const readout = [];
  for (const view of VIEWS) {
    const svg = document.querySelector(`svg.view[data-view="${view}"]`);
    const t = scene.transforms[view];
    const layer = svg.querySelector(".picks");
    const notes = document.querySelector(`ul.pick-notes[data-view="${view}"]`);
    layer.replaceChildren();
    notes.replaceChildren();
    for (const e of results.epipolar.filter((r) => r.view === view)) {
      const drawn = drawLine(layer, t, e.line, { class: "epipolar", "data-from": e.from,
        "data-view": view, stroke: PICK_COLOURS[e.index] });
      if (!drawn) notes.append(note(`the epipolar line of the point of view ${e.from} misses the frame`));
    }
    picks.lines.filter((l) => l.view === view).forEach((l) => drawLine(layer, t, l.line,
      { class: "picked-line", "data-view": view }));
    for (const tr of results.transfers.filter((r) => r.view === view)) {
      const what = `${tr.route}`;
      if (!tr.point && !tr.line) {
        notes.append(...diagnosticNotes(`${what}: undefined`, tr.diagnostics));
        continue;
      }
      if (tr.line) {
        if (!drawLine(layer, t, tr.line, { class: "transfer-line", "data-route": tr.route })) {
          notes.append(note(`the transferred line ${fmt(tr.line)} misses the frame`));
        }
      } else {
        const at = affine(tr.point);
        if (at && t.inside(at)) {
          const [cx, cy] = t.toScreen(at);
          layer.append(s("circle", { class: `transfer ${tr.route.split("/")[0]}`,
            "data-route": tr.route, cx, cy, r: tr.route.startsWith("epipolar") ? 9 : 5 },
          s("title", {}, `${tr.route}: ${fmt(at)}`)));
        } else {
          notes.append(note(`the ${tr.route} point ${at ? `${fmt(at)} lies outside the frame`
            : "is at infinity"}`));
        }
      }
      notes.append(...diagnosticNotes(what, tr.diagnostics));
      const marker = { "trifocal/transfer/points": "● ", "epipolar/transfer": "○ " }[tr.route] ?? "";
      readout.push(h("li", { class: "transfer-readout" }, marker, `${tr.route} into view ${view}: `,
        h("code", {}, fmt(tr.point ?? tr.line)), tr.code ? ` (${tr.code})` : ""));
    }
    picks.points.filter((p) => p.view === view).forEach((p) => {
      const [cx, cy] = t.toScreen(p.at);
      layer.append(s("circle", { class: "picked", "data-view": view, "data-at": p.at, cx, cy, r: 4,
        fill: PICK_COLOURS[picks.points.indexOf(p)] }));
    });
  }
  const placed = [
    ...picks.points.map((p) => h("li", {}, `point in view ${p.view}: `, h("code", {}, fmt(p.at)),
      "; its epipolar lines ", ...results.epipolar.filter((e) => e.from === p.view)
        .map((e) => h("code", {}, `l${e.view} = ${fmt(e.line)}`)))),
    ...picks.lines.map((l) => h("li", {}, `line in view ${l.view}: `, h("code", {}, fmt(l.line)))),
  ];
  $("picks").replaceChildren(h("ul", {}, placed, readout));
}

function barChart(check) {
  const residuals = FAMILIES.flatMap((family) => check.constraints[family].residuals
    .map((value, index) => ({ family, index, value })));
  const largest = Math.max(1, ...residuals.map((r) => r.value));
  const logMax = Math.ceil(Math.log10(largest)), logMin = -17;
  const [left, top, bottom, barWidth, gap] = [58, 12, 190, 13, 16];
  const y = (value) => bottom - (Math.max(Math.log10(value), logMin) - logMin) / (logMax - logMin)
    * (bottom - top);
  const svg = s("svg", { id: "bars-svg", width: left + 42 * (barWidth + 2) + 7 * gap + 130, height: 232,
    "data-log-min": logMin, "data-log-max": logMax, "data-top": top, "data-bottom": bottom,
    role: "img", "aria-label": "the 42 residuals, log scale" });
  for (let d = logMin; d <= logMax; d += 2) {
    svg.append(s("line", { class: "grid", x1: left, x2: svg.getAttribute("width"), y1: y(10 ** d),
      y2: y(10 ** d) }), s("text", { class: "axis", x: left - 4, y: y(10 ** d) + 3 }, `1e${d}`));
  }
  let x = left + 4;
  for (const family of FAMILIES) {
    const group = residuals.filter((r) => r.family === family);
    const satisfied = check.constraints[family].satisfied;
    svg.append(s("text", { class: `family ${satisfied ? "ok" : "bad"}`, x, y: bottom + 16 },
      family.replace("_", " ")), s("text", { class: "family-count", x, y: bottom + 30 },
      `${group.length}, max ${fmt(check.constraints[family].max, 2)}`));
    const start = x;
    for (const r of group) {
      const barTop = r.value > 0 ? y(r.value) : bottom - 1;
      svg.append(s("rect", { class: `bar ${r.value <= scene.tolerance ? "ok" : "bad"}`,
        "data-family": r.family, "data-index": r.index, "data-value": r.value, x, y: barTop,
        width: barWidth, height: bottom - barTop },
      s("title", {}, `${family} ${r.index + 1}: ${r.value}`)));
      x += barWidth + 2;
    }
    x = Math.max(x, start + 62) + gap;     // room for the family's name
  }
  const ty = y(scene.tolerance);
  svg.append(s("line", { class: "tolerance", x1: left, x2: x, y1: ty, y2: ty,
    "data-tolerance": scene.tolerance }), s("text", { class: "tolerance-label", x: x + 2,
    y: ty + 3 }, `tolerance ${fmt(scene.tolerance)}`),
  s("text", { class: "axis-title", x: 8, y: (top + bottom) / 2,
    transform: `rotate(-90 8 ${(top + bottom) / 2})` }, "normalised residual (log)"));
  return svg;
}

function verdict(name, v) {
  const mark = (ok) => (ok ? "✓" : "✗");
  return h("div", { class: `verdict ${v.certified ? "ok" : "bad"}`, "data-theorem": name },
    h("b", {}, name), h("span", {}, ` satisfied ${mark(v.satisfied)} · hypotheses hold `
      + `${mark(v.hypotheses_hold)} · certified ${mark(v.certified)}`), h("p", {}, v.detail));
}

function renderCheck() {
  const check = scene.check;
  $("check-panel").hidden = false;
  $("verdicts").replaceChildren(
    h("p", { id: "distance", "data-distance": check.distance },
      `Distance to the manifold ${fmt(check.distance)} (tolerance ${fmt(scene.tolerance)}): `,
      h("b", {}, check.is_trifocal ? "trifocal" : "not trifocal")),
    verdict("Theorem 4", check.theorem4), verdict("Theorem 5", check.theorem5));
  $("bars").replaceChildren(barChart(check));
  $("check-notes").replaceChildren(...diagnosticNotes("check", check.diagnostics));
}

function renderEstimate() {
  const est = scene.estimate;
  $("estimate-panel").hidden = !est;
  if (!est) return;
  const body = scene.body;
  const inliers = (est.inliers?.points ?? []).filter(Boolean).length
    + (est.inliers?.lines ?? []).filter(Boolean).length;
  const total = (body.points?.length ?? 0) + (body.lines?.length ?? 0) + (body.segments?.length ?? 0);
  $("estimate-summary").replaceChildren(
    `method ${est.method}: RMS `, h("b", { id: "rms", "data-rms": est.rms }, `${fmt(est.rms)} px`),
    ` on ${inliers} inliers of ${total}; distance to the manifold ${fmt(est.distance)}; `
    + `${est.iterations} iterations, ${est.converged ? "converged" : "not converged"}. `,
    h("span", { class: "key inlier" }, "● inlier"), " ", h("span", { class: "key outlier" }, "● outlier"));
  $("estimate-notes").replaceChildren(...diagnosticNotes("estimate", est.diagnostics),
    ...VIEWS.flatMap((k) => diagnosticNotes(`transfers into view ${k}`,
      scene.transferred?.[k].diagnostics)));
  const rows = [];
  // The length of each residual vector drawn (observed point to its transfer), per view.
  const vector = (p, index) => VIEWS.map((k) => {
    const to = scene.transferred?.[k].points_k[index];
    const at = to && affine(to);
    return at ? Math.hypot(at[0] - p[k - 1][0], at[1] - p[k - 1][1]) : null;
  });
  (body.points ?? []).forEach((p, index) => {
    const inlier = est.inliers?.points?.[index] ?? true;
    rows.push(h("tr", { class: inlier ? "inlier" : "outlier", "data-index": index },
      h("td", {}, `point ${index}`), ...p.map((xy) => h("td", {}, fmt(xy, 5))),
      h("td", {}, fmt(est.residuals?.points?.[index], 3)),
      h("td", {}, scene.transferred ? fmt(vector(p, index), 3) : "—"),
      h("td", {}, inlier ? "inlier" : "outlier")));
  });
  (body.segments ?? body.lines ?? []).forEach((l, index) => {
    const inlier = est.inliers?.lines?.[index] ?? true;
    rows.push(h("tr", { class: inlier ? "inlier" : "outlier", "data-line-index": index },
      h("td", {}, `line ${index}`), ...l.map((v) => h("td", {}, fmt(v, 4))),
      h("td", {}, fmt(est.residuals?.lines?.[index], 3)), h("td", {}, "—"),
      h("td", {}, inlier ? "inlier" : "outlier")));
  });
  $("correspondences").replaceChildren(h("thead", {}, h("tr", {}, ...["", "view 1", "view 2",
    "view 3", "residual (px)", "to its transfers (px)", ""].map((c) => h("th", {}, c)))),
  h("tbody", {}, rows));
}

function renderInputNotes() {
  $("input-notes").replaceChildren(...scene.notes.flatMap(([what, d]) => diagnosticNotes(what, d)));
}

// ---------------------------------------------------------------------------- state, events

// data-state (idle, busy, ready, problem) and data-done (answers drawn so far) let a test
// wait for the page.
function setState(name, text = "") {
  document.body.dataset.state = name;
  if (name !== "busy") document.body.dataset.done = Number(document.body.dataset.done ?? 0) + 1;
  $("status").textContent = text;
}

function showProblem(error) {
  const box = $("problem");
  if (!(error instanceof Problem)) {
    error = new Problem({ title: "The page failed", detail: String(error?.stack ?? error) }, "the page");
  }
  const p = error.problem;
  box.hidden = false;
  box.replaceChildren(
    h("p", { class: "problem-title" }, h("b", {}, p.title ?? "Problem"),
      p.status ? ` (${p.status})` : "", ` from ${error.route}`),
    p.detail ? h("p", { class: "problem-detail" }, p.detail) : null,
    p.code ? h("p", {}, "code ", h("code", {}, p.code)) : null,
    Array.isArray(p.errors) ? h("ul", {}, p.errors.map((e) =>
      h("li", {}, h("code", {}, (e.loc ?? []).join(".")), ` ${e.msg}`))) : null,
    p.type ? h("p", { class: "problem-type" }, p.type) : null);
  setState("problem", "");
}

async function show() {
  $("problem").hidden = true;
  setState("busy", "computing…");
  picks = { points: [], lines: [] };
  scene = null;                 // nothing of an earlier input stays on the page
  for (const id of ["views", "picks", "input-notes", "bars", "verdicts", "check-notes"]) {
    $(id).replaceChildren();
  }
  $("check-panel").hidden = $("estimate-panel").hidden = true;
  try {
    scene = await computeScene(readInput($("input").value));
    renderInputNotes();
    renderViews();
    renderPicks({ epipolar: [], transfers: [] });
    renderCheck();
    renderEstimate();
    setState("ready", "");
  } catch (error) {
    showProblem(error);
  }
}

async function updatePicks() {
  setState("busy", "computing…");
  try {
    const points = await pointResults(picks.points);
    const lines = await lineResults(picks.lines);
    renderPicks({ epipolar: points.epipolar, transfers: [...points.transfers, ...lines] });
    setState("ready", "");
  } catch (error) {
    showProblem(error);
  }
}

// A pick goes into a list of at most two, one per view: a third view starts again.
function addPick(list, pick) {
  const kept = list.filter((p) => p.view !== pick.view);
  return kept.length >= 2 ? [pick] : [...kept, pick];
}

function listen(svg, view, t) {
  let start = null, rubber = null;
  const local = (event) => {
    const box = svg.getBoundingClientRect();
    return [event.clientX - box.left, event.clientY - box.top];
  };
  svg.addEventListener("pointerdown", (event) => {
    start = local(event);
    svg.setPointerCapture(event.pointerId);
  });
  svg.addEventListener("pointermove", (event) => {
    if (!start) return;
    const [u, v] = local(event);
    rubber?.remove();
    rubber = s("line", { class: "rubber", x1: start[0], y1: start[1], x2: u, y2: v });
    svg.append(rubber);
  });
  svg.addEventListener("pointerup", (event) => {
    if (!start) return;
    const end = local(event);
    rubber?.remove();
    rubber = null;
    const [p, q] = [t.toImage(start), t.toImage(end)];
    const dragged = Math.hypot(end[0] - start[0], end[1] - start[1]) > 6;
    start = null;
    if (dragged) {
      // The line through two pixels: (p, 1) x (q, 1).
      const line = [p[1] - q[1], q[0] - p[0], p[0] * q[1] - p[1] * q[0]];
      picks.lines = addPick(picks.lines, { view, line });
    } else {
      picks.points = addPick(picks.points, { view, at: p });
    }
    updatePicks();
  });
}

function loadExample(example) {
  $("input").value = JSON.stringify(example);
  show();
}

function setUp() {
  $("key").addEventListener("input", (event) => setKey(event.target.value));
  $("show").addEventListener("click", show);
  $("example-cameras").addEventListener("click", () => loadExample(README_CAMERAS));
  $("example-tensor").addEventListener("click", () => loadExample(PROP27_TENSOR));
  const input = $("input");
  input.addEventListener("dragover", (event) => event.preventDefault());
  input.addEventListener("drop", async (event) => {
    event.preventDefault();
    const file = event.dataTransfer.files[0];
    if (file) { input.value = await file.text(); show(); }
  });
  setState("idle");
}

setUp();
