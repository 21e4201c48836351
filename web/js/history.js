// The history: deliveries filtered by status, rooms, time and text in one's own notes,
// newest first, older pages on demand, and the same filter as a CSV download.

import { api } from "./api.js";
import { submitting } from "./forms.js";
import { statusBadges } from "./queue.js";
import { fmtTime, h, roomLabel, route } from "./util.js";

/** "on time by 4 min", "late by 2 min", "just on time": a delivery's lateness in words. */
export function fmtLateness(seconds) {
  if (typeof seconds !== "number") return "";
  const abs = Math.abs(seconds);
  const span = abs < 90 ? `${Math.round(abs)} s` : abs < 5400 ? `${Math.round(abs / 60)} min` : `${(abs / 3600).toFixed(1)} h`;
  if (abs < 1) return "just on time";
  return seconds < 0 ? `on time by ${span}` : `late by ${span}`;
}

/** The lateness as a coloured phrase (green early, red late). */
export function latenessBadge(d) {
  return h("span", { class: d.lateness_s > 0 ? "late-by" : "early-by" }, fmtLateness(d.lateness_s));
}

const dateTime = new Intl.DateTimeFormat(undefined, {
  month: "short",
  day: "numeric",
  hour: "2-digit",
  minute: "2-digit",
  hourCycle: "h23",
});
const fmtWhen = (iso) => (iso ? dateTime.format(new Date(iso)) : "—");

/**
 * Set up the history card on `page`. Returns `fillHistoryRooms(rooms)` and
 * `refreshHistory()` (the first page of the current filter).
 */
export function setupHistory(page) {
  const { $ } = page;
  const form = $("history-form");
  let cursor = null;

  function filters() {
    const out = {};
    for (const name of ["status", "from_room", "to_room", "q"]) {
      const value = form[name].value.trim();
      if (value) out[name] = value;
    }
    for (const name of ["since", "until"]) {
      // datetime-local is the browser's local time: send it with its offset
      if (form[name].value) out[name] = new Date(form[name].value).toISOString();
    }
    return out;
  }

  function row(d) {
    const delivered = d.delivered_at ? [fmtWhen(d.delivered_at), " ", latenessBadge(d)] : "—";
    return h(
      "tr",
      { dataset: { id: d.id, status: d.status } },
      h("td", { class: "num" }, `#${d.id}`),
      h("td", {}, route(d)),
      h("td", {}, d.owner),
      h("td", {}, statusBadges(d)),
      h("td", { class: "nowrap" }, fmtWhen(d.created_at)),
      h("td", { class: "nowrap h-pickup" }, fmtWhen(d.picked_up_at)),
      h("td", { class: "h-delivered" }, delivered),
      h("td", { class: "nowrap" }, fmtTime(d.deadline)),
      h("td", { class: "h-note" }, d.note ?? ""),
    );
  }

  async function load({ more = false } = {}) {
    const query = { ...filters(), limit: "25" };
    if (more && cursor) query.cursor = String(cursor);
    const answer = await api.history(query);
    const rows = answer.data.map(row);
    if (more) $("history-rows").append(...rows);
    else $("history-rows").replaceChildren(...rows);
    cursor = answer.next_cursor;
    $("history-more").hidden = !cursor;
    const shown = $("history-rows").children.length;
    $("history-empty").hidden = shown > 0;
    $("history-count").textContent = `${shown}${cursor ? "+" : ""} shown`;
  }

  form.addEventListener("submit", (event) => {
    event.preventDefault();
    submitting(form, () => load());
  });
  $("history-more").addEventListener("click", () => submitting(form, () => load({ more: true })));
  $("history-csv").addEventListener("click", () =>
    submitting(form, async () => {
      const text = await api.historyCsv(filters());
      const url = URL.createObjectURL(new Blob([text], { type: "text/csv" }));
      const link = h("a", { href: url, download: "deliveries.csv", hidden: true });
      document.body.append(link);
      link.click();
      link.remove();
      setTimeout(() => URL.revokeObjectURL(url), 10_000);
    }),
  );

  function fillHistoryRooms(rooms) {
    for (const id of ["history-from", "history-to"]) {
      const select = $(id);
      const kept = select.value;
      select.replaceChildren(h("option", { value: "" }, "any"), ...rooms.map((r) => h("option", { value: r.name }, roomLabel(r.name))));
      select.value = kept;
    }
  }

  const refreshHistory = () => submitting(form, () => load());

  return { fillHistoryRooms, refreshHistory };
}
