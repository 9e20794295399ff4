// The panels in words and bars: the check (42 residuals, Theorems 4 and 5, distance), the
// estimate (every correspondence, inliers and outliers, RMS), notes and problems.

import { Problem } from "./api.js";
import { affine, diagnosticNotes, fmt, h, s } from "./draw.js";
import { VIEWS } from "./scene.js";

const FAMILIES = ["rank", "epipolar", "vertical", "row", "column", "extended_rank"];
const $ = (id) => document.getElementById(id);

// The 42 residuals as bars on a log scale, family by family, against the tolerance.
function barChart(check, tolerance) {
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
      const barTop = Math.min(y(r.value), bottom - 1);    // 0 and below the floor: 1 px
      svg.append(s("rect", { class: `bar ${r.value <= tolerance ? "ok" : "bad"}`,
        "data-family": r.family, "data-index": r.index, "data-value": r.value, x, y: barTop,
        width: barWidth, height: bottom - barTop },
      s("title", {}, `${family} ${r.index + 1}: ${r.value}`)));
      x += barWidth + 2;
    }
    x = Math.max(x, start + 62) + gap;     // room for the family's name
  }
  const ty = y(tolerance);
  svg.append(s("line", { class: "tolerance", x1: left, x2: x, y1: ty, y2: ty,
    "data-tolerance": tolerance }), s("text", { class: "tolerance-label", x: x + 2,
    y: ty + 3 }, `tolerance ${fmt(tolerance)}`),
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

export function renderCheck(scene) {
  const { check, tolerance } = scene;
  $("check-panel").hidden = false;
  $("verdicts").replaceChildren(
    h("p", { id: "distance", "data-distance": check.distance },
      `Distance to the manifold ${fmt(check.distance)} (tolerance ${fmt(tolerance)}): `,
      h("b", {}, check.is_trifocal ? "trifocal" : "not trifocal")),
    verdict("Theorem 4", check.theorem4), verdict("Theorem 5", check.theorem5));
  $("bars").replaceChildren(barChart(check, tolerance));
  $("check-notes").replaceChildren(...diagnosticNotes("check", check.diagnostics));
}

export function renderEstimate(scene) {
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
  // The estimate lists the lines, then the segments, in inliers.lines and residuals.lines.
  const lineRows = [...(body.lines ?? []).map((l) => ["line", l]),
    ...(body.segments ?? []).map((l) => ["segment", l])];
  lineRows.forEach(([kind, l], index) => {
    const inlier = est.inliers?.lines?.[index] ?? true;
    rows.push(h("tr", { class: inlier ? "inlier" : "outlier", "data-line-index": index },
      h("td", {}, `${kind} ${index}`), ...l.map((v) => h("td", {}, fmt(v, 4))),
      h("td", {}, fmt(est.residuals?.lines?.[index], 3)), h("td", {}, "—"),
      h("td", {}, inlier ? "inlier" : "outlier")));
  });
  $("correspondences").replaceChildren(h("thead", {}, h("tr", {}, ...["", "view 1", "view 2",
    "view 3", "residual (px)", "to its transfers (px)", ""].map((c) => h("th", {}, c)))),
  h("tbody", {}, rows));
}

export function renderInputNotes(scene) {
  $("input-notes").replaceChildren(...scene.notes.flatMap(([what, d]) => diagnosticNotes(what, d)));
}

// The service's problem detail (or the page's own, when it never reached the service).
export function showProblem(error) {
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
}

