// Drawing helpers: DOM and SVG elements, the view transform, a line clipped to a frame.
// Nothing here is geometry of cameras: points and lines arrive from the service.

const SVG_NS = "http://www.w3.org/2000/svg";

function build(element, attrs, children) {
  for (const [name, value] of Object.entries(attrs || {})) {
    if (value === undefined || value === null || value === false) continue;
    element.setAttribute(name, value === true ? "" : String(value));
  }
  for (const child of [children ?? []].flat(Infinity)) {
    if (child === null || child === undefined || child === false) continue;
    element.append(child instanceof Node ? child : document.createTextNode(String(child)));
  }
  return element;
}

export const h = (tag, attrs, ...children) => build(document.createElement(tag), attrs, children);
export const s = (tag, attrs, ...children) =>
  build(document.createElementNS(SVG_NS, tag), attrs, children);

export function fmt(x, digits = 4) {
  if (x === null || x === undefined) return "—";
  if (typeof x === "boolean") return String(x);
  if (Array.isArray(x)) return `(${x.map((v) => fmt(v, digits)).join(", ")})`;
  if (x === 0) return "0";
  const a = Math.abs(x);
  return a >= 1e-3 && a < 1e5 ? String(+x.toPrecision(digits))
    : (+x.toPrecision(digits)).toExponential();
}

// A homogeneous image point (x, y, w) in the view's coordinates, or null at infinity.
export function affine(m) {
  const scale = Math.hypot(m[0], m[1], m[2]);
  return Math.abs(m[2]) > 1e-12 * scale ? [m[0] / m[2], m[1] / m[2]] : null;
}

// The frame [x0, y0, x1, y1] (image coordinates) drawn in a box `width` pixels wide:
// screen = (image - origin) * scale, the same scale for x and y (image y points down, as
// the SVG's does). The transform is written on the <svg> as data-x0, data-y0, data-scale.
export class ViewTransform {
  constructor(frame, width, maxHeight, pad = 14) {
    const [x0, y0, x1, y1] = frame;
    this.frame = frame;
    this.scale = Math.min((width - 2 * pad) / (x1 - x0), (maxHeight - 2 * pad) / (y1 - y0));
    this.width = width;
    this.height = (y1 - y0) * this.scale + 2 * pad;
    this.x0 = x0 - pad / this.scale;
    this.y0 = y0 - pad / this.scale;
  }
  toScreen([x, y]) { return [(x - this.x0) * this.scale, (y - this.y0) * this.scale]; }
  toImage([u, v]) { return [u / this.scale + this.x0, v / this.scale + this.y0]; }
  inside([x, y]) {
    const [x0, y0, x1, y1] = this.frame;
    return x >= x0 && x <= x1 && y >= y0 && y <= y1;
  }
}

// The part of the line a x + b y + c = 0 inside the frame, as two image points, or null.
export function clipLine([a, b, c], [x0, y0, x1, y1]) {
  const hits = [];
  const tolerance = 1e-9 * Math.max(x1 - x0, y1 - y0);
  for (const x of [x0, x1]) if (Math.abs(b) > 1e-300) hits.push([x, -(a * x + c) / b]);
  for (const y of [y0, y1]) if (Math.abs(a) > 1e-300) hits.push([-(b * y + c) / a, y]);
  const inside = hits.filter(([x, y]) => x >= x0 - tolerance && x <= x1 + tolerance
    && y >= y0 - tolerance && y <= y1 + tolerance);
  let best = null;
  for (const p of inside) {
    for (const q of inside) {
      const d = Math.hypot(p[0] - q[0], p[1] - q[1]);
      if (!best || d > best.d) best = { p, q, d };
    }
  }
  return best && best.d > 0 ? [best.p, best.q] : null;
}

// Where the ray from the frame's centre in direction (dx, dy) leaves the frame.
export function borderPoint([dx, dy], [x0, y0, x1, y1]) {
  const cx = (x0 + x1) / 2, cy = (y0 + y1) / 2;
  const hx = (x1 - x0) / 2, hy = (y1 - y0) / 2;
  const t = Math.min(dx ? hx / Math.abs(dx) : Infinity, dy ? hy / Math.abs(dy) : Infinity);
  return [cx + t * dx, cy + t * dy];
}

export function note(text, cls = "") { return h("li", { class: cls }, text); }

// A service's diagnostics in words, each degeneracy by its name, code and detail.
export function diagnosticNotes(what, diagnostics) {
  const items = [];
  for (const d of diagnostics?.degeneracies ?? []) {
    items.push(h("li", { class: "degeneracy", "data-code": d.code },
      h("b", {}, `${what}: ${d.name}`), ` (${d.code}) — ${d.detail}`));
  }
  for (const w of diagnostics?.warnings ?? []) items.push(note(`${what}: ${w}`, "warning"));
  return items;
}
