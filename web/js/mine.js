// "My deliveries": the signed-in user's own deliveries, with feedback and cancel.

import { latenessBadge } from "./history.js";
import { statusBadges } from "./queue.js";
import { fmtDue, fmtTime, h, KeyedList, route } from "./util.js";

const FINISHED_SHOWN = 5;
const OPEN = new Set(["queued", "waiting", "needs_input", "active"]);
const FEEDBACK = [
  [
    "wait",
    "Wait",
    "Hold it until you send Critical or Minor. Not picked up yet: back on the queue as waiting, " +
      "and the robot is free for other work at once (the hold ends after 10 min). Its parcel " +
      "aboard: the robot waits at most 60 s, then goes on with it. Wait again never holds it " +
      "past 15 min after the first Wait.",
  ],
  ["critical", "Critical", "Raise it above all normal work"],
  ["minor", "Minor", "Lower it below normal work"],
];

export class MineView {
  /**
   * @param {HTMLUListElement} list
   * @param {{onFeedback: (id, kind) => void, onCancel: (id) => void, onSequence: (item) => void}} actions
   */
  constructor(list, actions) {
    this.actions = actions;
    this.items = new Map();
    this.rows = new KeyedList(list, {
      key: (d) => String(d.id),
      signature: (d) => JSON.stringify([d.status, d.position, d.feedback, d.late, d.deadline, d.dispatch, d.note, d.busy, d.delivered_at, d.eta, d.status_text]),
      render: (d, el) => this.#render(d, el),
    });
  }

  /** Replace the whole list (from GET /api/deliveries?mine=true). */
  setAll(deliveries) {
    this.items = new Map(deliveries.map((d) => [d.id, d]));
    this.#update();
  }

  /** One delivery changed (an action's answer): show it at once. */
  put(delivery) {
    this.items.set(delivery.id, { ...this.items.get(delivery.id), ...delivery, busy: false });
    this.#update();
  }

  /** Positions from the live queue, which may be fresher than the last full load. */
  applyQueue(queueItems) {
    let changed = false;
    for (const q of queueItems) {
      const d = this.items.get(q.id);
      if (d && (d.position !== q.position || d.status !== q.status || d.feedback !== q.feedback || d.late !== q.late)) {
        Object.assign(d, { position: q.position, status: q.status, feedback: q.feedback, late: q.late, dispatch: q.dispatch });
        changed = true;
      }
    }
    if (changed) this.#update();
  }

  setBusy(id, busy) {
    const d = this.items.get(id);
    if (d) {
      d.busy = busy;
      this.#update();
    }
  }

  get needingInput() {
    return [...this.items.values()].filter((d) => d.status === "needs_input");
  }

  #update() {
    const open = [...this.items.values()].filter((d) => OPEN.has(d.status));
    const closed = [...this.items.values()].filter((d) => !OPEN.has(d.status));
    open.sort((a, b) => (a.position ?? 1e9) - (b.position ?? 1e9) || a.id - b.id);
    closed.sort((a, b) => String(b.finished_at ?? b.updated_at).localeCompare(String(a.finished_at ?? a.updated_at)));
    // every open one, then the latest few finished (the history view has the rest)
    this.rows.update([...open, ...closed.slice(0, FINISHED_SHOWN)]);
    document.getElementById("mine-count").textContent = `${open.length} open`;
  }

  #render(d, el) {
    const li = el ?? h("li", { class: "mine-row" });
    li.dataset.id = d.id;
    li.dataset.status = d.status;
    li.dataset.position = d.position ?? "";
    const open = OPEN.has(d.status);
    const head = h(
      "div",
      { class: "mine-head" },
      h("span", { class: "mine-what" }, h("strong", {}, `#${d.id}`), ` ${d.command} `, h("span", { class: "nowrap" }, route(d))),
      h("span", { class: "mine-state" }, statusBadges(d)),
    );
    const meta = h(
      "p",
      { class: "mine-meta small" },
      open && d.position ? h("strong", { class: "mine-pos" }, `position ${d.position}`) : null,
      open && d.position ? " · " : "",
      d.delivered_at
        ? [`delivered ${fmtTime(d.delivered_at)} · `, latenessBadge(d)]
        : open
          ? `due ${fmtTime(d.deadline)} (${fmtDue(d.deadline)})`
          : `${d.status} ${fmtTime(d.finished_at ?? d.updated_at)} · was due ${fmtTime(d.deadline)}`,
      open && d.eta?.delivered_at
        ? h("span", { class: "mine-eta", title: "when the planner expects it delivered, by its own estimates" }, ` · expected ${fmtTime(d.eta.delivered_at)}`)
        : null,
      d.failure_reason ? ` · ${d.failure_reason}` : "",
    );
    const now = d.status_text && open ? h("p", { class: "mine-status small" }, d.status_text) : null;
    const note = d.note ? h("p", { class: "mine-note small" }, h("span", { class: "sr-only" }, "Note: "), d.note) : null;
    const buttons = open
      ? h(
          "div",
          { class: "mine-actions", role: "group", "aria-label": `Feedback for delivery ${d.id}` },
          FEEDBACK.map(([kind, label, title]) =>
            h(
              "button",
              {
                type: "button",
                class: `btn btn-small fb-btn fb-${kind}`,
                title,
                "aria-pressed": String(d.feedback === kind),
                disabled: d.busy || d.status === "needs_input",
                dataset: { action: kind, focusKey: `m-${d.id}-${kind}` },
                onclick: () => this.actions.onFeedback(d.id, kind),
              },
              label,
            ),
          ),
          d.status === "needs_input"
            ? h("button", { type: "button", class: "btn btn-small btn-primary", dataset: { action: "sequence", focusKey: `m-${d.id}-seq` }, onclick: () => this.actions.onSequence(d) }, "Give sequence")
            : null,
          h(
            "button",
            { type: "button", class: "btn btn-small btn-danger", disabled: d.busy, dataset: { action: "cancel", focusKey: `m-${d.id}-cancel` }, onclick: () => this.actions.onCancel(d.id) },
            "Cancel",
          ),
        )
      : null;
    li.replaceChildren(head, now ?? "", meta, note ?? "", buttons ?? "");
    return li;
  }
}
