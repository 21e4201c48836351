// Statistics: punctuality, delivery times and throughput of a window, with two charts
// drawn as SVG from the data — deliveries per room pair, and each robot's time shares.

import { api } from "./api.js";
import { submitting } from "./forms.js";
import { h, roomLabel } from "./util.js";

const SVG = "http://www.w3.org/2000/svg";
const WINDOWS = { day: 24, week: 24 * 7 };

function s(tag, attrs = {}, ...children) {
  const el = document.createElementNS(SVG, tag);
  for (const [k, v] of Object.entries(attrs)) el.setAttribute(k, String(v));
  for (const c of children) el.append(c instanceof Node ? c : document.createTextNode(String(c)));
  return el;
}

const pct = (x) => (typeof x === "number" ? `${Math.round(x * 100)} %` : "—");
const mins = (sec) => (typeof sec === "number" ? (sec < 90 ? `${Math.round(sec)} s` : `${(sec / 60).toFixed(1)} min`) : "—");

/** A horizontal bar chart: one bar per room pair, its length the count. */
export function pairsChart(pairs) {
  const rows = pairs.slice(0, 8);
  const width = 420;
  const bar = 18;
  const gap = 6;
  const labelW = 170;
  const max = Math.max(1, ...rows.map((p) => p.count));
  const height = Math.max(1, rows.length) * (bar + gap) + 4;
  const svg = s("svg", { viewBox: `0 0 ${width} ${height}`, class: "chart", role: "img", "aria-label": "Deliveries per room pair" });
  rows.forEach((p, i) => {
    const y = i * (bar + gap) + 2;
    const w = ((width - labelW - 40) * p.count) / max;
    const name = `${p.from_room ?? "here"} → ${p.to_room}`;
    svg.append(
      s("text", { x: labelW - 6, y: y + bar - 5, "text-anchor": "end", class: "chart-label" }, name),
      s("rect", { x: labelW, y, width: Math.max(1, w), height: bar, rx: 3, class: "chart-bar" }, s("title", {}, `${roomLabel(p.from_room ?? "")} → ${roomLabel(p.to_room)}: ${p.count}`)),
      s("text", { x: labelW + w + 6, y: y + bar - 5, class: "chart-value" }, p.count),
    );
  });
  return svg;
}

/** One stacked bar per robot: working, waiting, parked. */
export function robotsChart(robots) {
  const width = 420;
  const bar = 18;
  const gap = 8;
  const labelW = 60;
  const height = Math.max(1, robots.length) * (bar + gap) + 22;
  const svg = s("svg", { viewBox: `0 0 ${width} ${height}`, class: "chart", role: "img", "aria-label": "Share of time each robot spent working, waiting and parked" });
  const span = width - labelW - 10;
  robots.forEach((r, i) => {
    const y = i * (bar + gap) + 2;
    let x = labelW;
    svg.append(s("text", { x: labelW - 6, y: y + bar - 5, "text-anchor": "end", class: "chart-label" }, r.robot_id));
    for (const part of ["working", "waiting", "parked"]) {
      const w = span * r[part];
      if (w > 0) svg.append(s("rect", { x, y, width: w, height: bar, class: `chart-${part}` }, s("title", {}, `${r.robot_id} ${part}: ${pct(r[part])}`)));
      x += w;
    }
  });
  const ly = robots.length * (bar + gap) + 14;
  ["working", "waiting", "parked"].forEach((part, i) => {
    svg.append(s("rect", { x: labelW + i * 110, y: ly - 9, width: 10, height: 10, class: `chart-${part}` }), s("text", { x: labelW + i * 110 + 14, y: ly, class: "chart-label" }, part));
  });
  return svg;
}

/** Set up the statistics card on `page`. Returns `refreshStats()`. */
export function setupStats(page) {
  const { $ } = page;
  const form = $("stats-form");

  async function load() {
    const hours = WINDOWS[form.window.value] ?? 24;
    const until = new Date();
    const since = new Date(until.getTime() - hours * 3600 * 1000);
    const st = await api.stats({ since: since.toISOString(), until: until.toISOString() });
    $("stats-figures").replaceChildren(
      ...[
        ["On time", pct(st.on_time_rate), "stat-on-time"],
        ["Median, submitted → delivered", mins(st.median_delivery_s), "stat-median"],
        ["90th percentile", mins(st.p90_delivery_s), "stat-p90"],
        ["Delivered per hour", st.deliveries_per_hour.toFixed(2), "stat-rate"],
        ["Submitted / delivered / failed", `${st.submitted} / ${st.delivered} / ${st.failed}`, "stat-counts"],
      ].map(([label, value, id]) => h("div", {}, h("dt", {}, label), h("dd", { id }, value))),
    );
    $("stats-pairs").replaceChildren(st.room_pairs.length ? pairsChart(st.room_pairs) : h("p", { class: "muted small" }, "No deliveries in this window."));
    $("stats-robots").replaceChildren(st.robots.length ? robotsChart(st.robots) : h("p", { class: "muted small" }, "No robot reported in this window."));
  }

  form.addEventListener("submit", (event) => {
    event.preventDefault();
    submitting(form, load);
  });
  form.window.addEventListener("change", () => submitting(form, load));

  return { refreshStats: () => submitting(form, load) };
}
