// The live queue: every open delivery in dispatch order, with its priority and, on
// demand, why it sits where it does (the Eq. 3–4 terms and the event history).

import { robotColour } from "./colours.js";
import { fmtClock, fmtDue, fmtNum, fmtTime, h, KeyedList, route } from "./util.js";

const TERMS = [
  ["deadline", "Deadline", "α·(1 − t/Tmax): the nearer the deadline, the higher"],
  ["order", "Order", "β·(1 − O/Omax): earlier submissions first"],
  ["location", "Location", "λ when the robot is already in the pick-up room"],
  ["feedback", "Feedback", "f(feedback): Critical raises, Minor lowers, Wait holds"],
];

export class QueueView {
  /**
   * @param {HTMLOListElement} list
   * @param {{history: (id) => object[], loadDetail: (id) => Promise<object|null>}} deps
   *   `history` gives the events this page saw for a delivery; `loadDetail` the full
   *   record when the user may read it (own deliveries; operators: all), else null.
   */
  constructor(list, { history, loadDetail }) {
    this.items = [];
    this.expanded = new Set();
    this.details = new Map(); // id -> detail (events with the owner's view)
    this.formulas = new Set(); // ids whose "details" (the formulas) are open
    this.history = history;
    this.loadDetail = loadDetail;
    this.rows = new KeyedList(list, {
      key: (item) => String(item.id),
      // remaining_s moves every fetch; leave it out so unchanged rows stay untouched.
      signature: (item) =>
        JSON.stringify([
          item.position, item.status, item.dispatch, item.feedback, item.late, item.robot_id,
          item.deadline, fmtNum(item.priority.total, 3), this.expanded.has(item.id),
          this.expanded.has(item.id) ? [item.priority, item.position_reason, this.history(item.id).length, this.details.get(item.id)?.events?.length] : 0,
        ]),
      render: (item, el) => this.#render(item, el),
    });
  }

  setItems(items) {
    this.items = items;
    this.rows.update(items);
  }

  refreshRow(id) {
    this.rows.touch(String(id));
    this.rows.update(this.items);
  }

  async toggle(id) {
    if (this.expanded.has(id)) {
      this.expanded.delete(id);
    } else {
      this.expanded.add(id);
      this.loadDetail(id).then((detail) => {
        if (detail) {
          this.details.set(id, detail);
          this.refreshRow(id);
        }
      });
    }
    this.refreshRow(id);
  }

  #render(item, el) {
    const li = el ?? h("li", { class: "q-row" });
    const open = this.expanded.has(item.id);
    li.dataset.id = item.id;
    li.dataset.position = item.position;
    li.classList.toggle("mine", item.mine);
    li.classList.toggle("open", open);
    const p = item.priority;
    const whyId = `why-${item.id}`;
    const main = h(
      "button",
      {
        type: "button",
        class: "q-main",
        "aria-expanded": String(open),
        "aria-controls": whyId,
        dataset: { focusKey: `q-${item.id}` },
        onclick: () => this.toggle(item.id),
      },
      h("span", { class: "q-pos", "aria-label": `position ${item.position}` }, item.position),
      h("span", { class: "q-what" }, h("strong", {}, `#${item.id}`), ` ${item.command} `, h("span", { class: "nowrap" }, route(item))),
      h("span", { class: "q-owner" }, item.mine ? h("strong", {}, "you") : item.owner),
      h("span", { class: "q-due" }, fmtTime(item.deadline)),
      h("span", { class: "q-state" }, statusBadges(item)),
      h(
        "span",
        { class: "q-prio", title: TERMS.map(([k, name]) => `${name} ${fmtNum(p[k])}`).join(", ") },
        priorityBar(p),
        h("span", { class: "num" }, fmtNum(p.total)),
      ),
    );
    const why = h("div", { class: "q-why", id: whyId, hidden: !open }, open ? this.#why(item) : null);
    li.replaceChildren(main, why);
    return li;
  }

  #why(item) {
    const p = item.priority;
    const detail = this.details.get(item.id);
    const rows = TERMS.map(([key, name, explain]) =>
      h("tr", {}, h("th", { scope: "row" }, name), h("td", { class: "num" }, fmtNum(p[key], 3)), h("td", { class: "muted" }, explain, termNote(key, item))),
    );
    rows.push(h("tr", { class: "total" }, h("th", { scope: "row" }, "Total"), h("td", { class: "num" }, fmtNum(p.total, 3)), h("td", { class: "muted" }, dispatchText(item))));
    const events = detail?.events?.length ? detail.events : this.history(item.id);
    const open = this.formulas.has(item.id);
    return [
      item.position_reason ? h("p", { class: "why-sentence" }, item.position_reason) : null,
      detail?.status_text ? h("p", { class: "why-status muted" }, `Now: ${detail.status_text}`) : null,
      h(
        "details",
        { class: "why-details", open, ontoggle: (e) => (e.currentTarget.open ? this.formulas.add(item.id) : this.formulas.delete(item.id)) },
        h("summary", {}, "details"),
        h("p", { class: "muted small" }, "Priority = deadline + order + location + feedback (Eq. 3–4)."),
        h("table", { class: "terms" }, h("caption", { class: "sr-only" }, `Priority of delivery ${item.id}`), h("tbody", {}, rows)),
      ),
      h("h4", { class: "small-head" }, "History"),
      events.length
        ? h("ol", { class: "history" }, events.slice(-12).map((e) => h("li", {}, h("time", { datetime: e.at }, fmtClock(e.at)), " ", h("strong", {}, e.kind), " ", eventSummary(e.data))))
        : h("p", { class: "muted small" }, "No events seen yet."),
    ];
  }
}

function termNote(key, item) {
  const p = item.priority;
  if (key === "deadline") return ` — due ${fmtDue(item.deadline)} (t = ${Math.round(p.remaining_s)} s)`;
  if (key === "order") return ` — rank ${p.order_rank + 1} among open tasks`;
  if (key === "location") return p.location ? " — the robot is there now" : "";
  if (key === "feedback") return item.feedback ? ` — ${item.feedback}` : " — none given";
  return "";
}

function dispatchText(item) {
  return {
    in_progress: "being carried out now",
    ready: "ready; dispatched in this order",
    held: "held (Wait): not dispatched until Critical, Minor or the hold times out",
    needs_input: "waiting for its owner to give a module sequence",
  }[item.dispatch] ?? item.dispatch;
}

/** The status, feedback and late flags of a delivery as small badges. */
export function statusBadges(item) {
  return [
    h("span", { class: `badge st-${item.status}` }, item.status.replace("_", " ")),
    item.feedback ? h("span", { class: `badge fb-${item.feedback}` }, item.feedback) : null,
    item.late ? h("span", { class: "badge late" }, "late") : null,
    // which robot holds it, in that robot's colour
    item.robot_id && item.status === "active"
      ? h("span", { class: "badge robot", dataset: { robot: item.robot_id }, style: `background:${robotColour(item.robot_id)}`, title: `held by robot ${item.robot_id}` }, item.robot_id)
      : null,
  ];
}

function priorityBar(p) {
  // Positive terms side by side; a negative feedback term (Minor) shows as a notch.
  const parts = ["deadline", "order", "location", "feedback"].map((k) => [k, Math.max(0, p[k])]);
  const sum = Math.max(2, parts.reduce((s, [, v]) => s + v, 0));
  return h(
    "span",
    { class: `pbar${p.feedback < 0 ? " negative" : ""}`, "aria-hidden": "true" },
    parts.map(([k, v]) => (v > 0 ? h("span", { class: `pb-${k}`, style: `width:${((100 * v) / sum).toFixed(1)}%` }) : null)),
  );
}

const ISO_TIME = /^\d{4}-\d\d-\d\dT\d\d:\d\d/;

/** A short human line for an event's data (never a note: the API strips them). */
export function eventSummary(data = {}) {
  const bits = [];
  for (const [k, v] of Object.entries(data)) {
    if (k === "note" || v === null || typeof v === "object") continue;
    const shown = typeof v === "number" ? +v.toFixed(3) : ISO_TIME.test(v) ? fmtClock(v) : v;
    bits.push(`${k.replaceAll("_", " ")} ${shown}`);
  }
  return bits.join(", ");
}
