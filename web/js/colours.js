// Each robot's colour on the dashboard: the map marker, its trail and route, the panel's
// selector and the queue's "held by" badge all use it. Assigned in the order robots are
// first seen (the page asks for them sorted by id), so a page shows r1, r2, … alike.
// None is a door colour (red, green, blue, yellow) or black (a closed door).

const PALETTE = ["#6b46c1", "#0e7490", "#be185d", "#4d7c0f", "#9a3412", "#1e3a8a", "#854d0e", "#334155"];
const assigned = new Map(); // robot id -> colour

export function robotColour(id) {
  if (!assigned.has(id)) assigned.set(id, PALETTE[assigned.size % PALETTE.length]);
  return assigned.get(id);
}

/** `colour` (#rrggbb) with alpha `a`, for trails. */
export function withAlpha(colour, a) {
  const n = Number.parseInt(colour.slice(1), 16);
  return `rgba(${(n >> 16) & 255}, ${(n >> 8) & 255}, ${n & 255}, ${a.toFixed(3)})`;
}
