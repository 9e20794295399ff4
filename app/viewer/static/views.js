// The three views: frames, epipoles, correspondences, and what the user placed, in SVG.
// Each <svg class="view"> carries its transform (data-x0, data-y0, data-scale) so that a test
// can map what is drawn back to image coordinates.

import { affine, borderPoint, clipLine, diagnosticNotes, fmt, h, note, s, ViewTransform }
  from "./draw.js";
import { others, VIEWS } from "./scene.js";

const PICK_COLOURS = ["#c2185b", "#1565c0"];

// The frame of a view: the image (sizes), else the extent of the data (an estimate's
// correspondences), else a square about the origin that holds the view's finite epipoles.
function frameOf(scene, view) {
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

function drawEpipoles(scene, view, t, layer, notes) {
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
    const [u, v] = t.toScreen(borderPoint(dir, t.frame));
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

function drawCorrespondences(scene, view, t, layer) {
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
      "data-inlier": String(inlier), cx, cy, r: 3 },
    s("title", {}, `point ${index}: residual ${fmt(est.residuals?.points?.[index])} px`)));
  });
  const lines = body.lines?.length ?? 0;   // the estimate lists the lines, then the segments
  (body.segments ?? []).forEach((seg, index) => {
    const inlier = est.inliers?.lines?.[lines + index] ?? true;
    const [x1, y1] = t.toScreen(seg[view - 1].slice(0, 2));
    const [x2, y2] = t.toScreen(seg[view - 1].slice(2));
    layer.append(s("line", { class: `corr-line ${inlier ? "inlier" : "outlier"}`, "data-index": index,
      "data-inlier": String(inlier), x1, y1, x2, y2 },
    s("title", {}, `segment ${index}: residual ${fmt(est.residuals?.lines?.[lines + index])} px`)));
  });
}

function drawLine(layer, t, line, attrs) {
  const ends = clipLine(line, t.frame);
  if (!ends) return false;
  const [[x1, y1], [x2, y2]] = ends.map((p) => t.toScreen(p));
  layer.append(s("line", { ...attrs, x1, y1, x2, y2, "data-line": line.join(",") }));
  return true;
}

// Draws the three views of `scene` into `box`; onPick({view, at} or {view, line}) for each
// click (a point) or drag (a line).
export function renderViews(scene, box, onPick) {
  box.replaceChildren();
  scene.transforms = {};
  for (const view of VIEWS) {
    const t = new ViewTransform(frameOf(scene, view), 400, 420);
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
    drawCorrespondences(scene, view, t, svg.querySelector(".data"));
    drawEpipoles(scene, view, t, svg.querySelector(".epipoles"), notes);
    listen(svg, view, t, onPick);
    box.append(h("figure", { class: "view-box" }, h("figcaption", {}, `View ${view}`), svg, notes,
      h("ul", { class: "notes pick-notes", "data-view": view })));
  }
}

// Draws the points and lines placed and the service's answers for them (pickResults).
export function renderPicks(scene, picks, results, readoutBox) {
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
  readoutBox.replaceChildren(h("ul", {}, placed, readout));
}

function listen(svg, view, t, onPick) {
  let start = null, rubber = null;
  const local = (event) => {
    const box = svg.getBoundingClientRect();
    return [event.clientX - box.left, event.clientY - box.top];
  };
  svg.addEventListener("pointerdown", (event) => {
    event.preventDefault();     // a drag draws a line; it selects no text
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
    // A drag is the line through its two ends, (p, 1) x (q, 1); a click is a point.
    onPick(dragged ? { view, line: [p[1] - q[1], q[0] - p[0], p[0] * q[1] - p[1] * q[0]] }
      : { view, at: p });
  });
}
