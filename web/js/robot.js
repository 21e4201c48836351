// The robot panel: the active task, module and behaviour, and the behaviour network's
// activation levels as bars against the selection threshold θ, for the robot chosen in
// its selector (the first one seen until someone chooses). Telemetry arrives at up to
// 10 Hz a robot; the panel redraws at most once per animation frame, reusing its elements.

import { robotColour } from "./colours.js";
import { fmtNum, h } from "./util.js";

export class RobotPanel {
  constructor() {
    this.el = {
      status: document.getElementById("robot-status"),
      task: document.getElementById("robot-task"),
      module: document.getElementById("robot-module"),
      behaviour: document.getElementById("robot-behaviour"),
      room: document.getElementById("robot-room"),
      carrying: document.getElementById("robot-carrying"),
      step: document.getElementById("robot-step"),
      threshold: document.getElementById("robot-threshold"),
      bars: document.getElementById("robot-bars"),
      route: document.getElementById("robot-route"),
      select: document.getElementById("robot-select"),
    };
    this.selected = null; // the robot shown
    this.onSelect = () => {};
    this.el.select.addEventListener("change", () => this.onSelect(this.el.select.value));
    this.latest = null;
    this.bars = new Map(); // behaviour -> {row, fill, value}
    this.pending = false;
    this.describeTask = (id) => (id ? `#${id}` : "—");
  }

  /** A robot was seen: offer it in the selector; the first one is shown. */
  offer(id) {
    const select = this.el.select;
    if (![...select.options].some((o) => o.value === id)) {
      const option = h("option", { value: id }, id);
      option.style.color = robotColour(id);
      select.append(option);
      select.hidden = select.options.length < 2;
    }
    if (this.selected === null) this.#choose(id);
  }

  /** Show robot `id`, from its latest telemetry `t` when there is one. */
  select(id, t) {
    this.#choose(id);
    if (t) this.update(t);
  }

  #choose(id) {
    this.selected = id;
    this.el.select.value = id;
    this.el.select.style.borderColor = robotColour(id);
    this.el.select.dataset.robot = id;
  }

  update(t) {
    if ((t.robot_id ?? t.id) !== this.selected) return;
    this.latest = t;
    if (this.pending) return;
    this.pending = true;
    requestAnimationFrame(() => {
      this.pending = false;
      this.#draw(this.latest);
    });
  }

  /** The module sequence of the active delivery: [{module, params, state}]. */
  setRoute(modules) {
    this.el.route.replaceChildren(
      ...modules.map((m, i) =>
        h(
          "li",
          { class: `route-step rs-${m.state}` },
          h("span", { class: "rs-n" }, i + 1),
          m.module.replaceAll("_", " "),
          m.params?.room ? ` ${m.params.room}` : "",
        ),
      ),
    );
  }

  #draw(t) {
    const e = this.el;
    setText(e.status, t.status ?? "—");
    e.status.dataset.status = t.status ?? "";
    setText(e.task, this.describeTask(t.delivery_id));
    setText(e.module, t.module?.replaceAll("_", " ") ?? "—");
    setText(e.behaviour, t.behaviour?.replaceAll("_", " ") ?? "—");
    const believed = t.believed_room ?? "?";
    const truth = t.true_room ?? "?";
    setText(e.room, believed === truth ? believed : `believes ${believed} (is in ${truth})`);
    setText(e.carrying, t.carrying ? `object of #${t.carrying}` : "nothing");
    setText(e.step, t.step != null ? String(t.step) : "—");

    const activations = t.activations ?? {};
    const names = Object.keys(activations);
    const threshold = typeof t.threshold === "number" ? t.threshold : null;
    setText(e.threshold, threshold != null ? `θ = ${fmtNum(threshold, 1)}` : "");
    // A scale that holds both the largest activation and θ, so the line stays in view.
    const top = Math.max(1e-9, threshold ?? 0, ...names.map((n) => activations[n])) * 1.1;
    e.bars.style.setProperty("--threshold", threshold != null ? `${((100 * threshold) / top).toFixed(2)}%` : "-10%");

    for (const [name, bar] of this.bars) {
      if (!(name in activations)) {
        bar.row.remove();
        this.bars.delete(name);
      }
    }
    for (const name of names) {
      let bar = this.bars.get(name);
      if (!bar) {
        const fill = h("span", { class: "bar-fill" });
        const value = h("span", { class: "bar-value num" });
        const row = h("div", { class: "bar", role: "meter", "aria-label": name, "aria-valuemin": "0" }, h("span", { class: "bar-name" }, name.replaceAll("_", " ")), h("span", { class: "bar-track" }, fill, h("span", { class: "bar-threshold" })), value);
        e.bars.append(row);
        bar = { row, fill, value };
        this.bars.set(name, bar);
      }
      const a = activations[name];
      bar.fill.style.width = `${Math.max(0, (100 * a) / top).toFixed(2)}%`;
      setText(bar.value, fmtNum(a, 1));
      bar.row.setAttribute("aria-valuenow", a.toFixed(2));
      bar.row.setAttribute("aria-valuemax", top.toFixed(2));
      bar.row.classList.toggle("chosen", name === t.behaviour);
      bar.row.classList.toggle("over", threshold != null && a >= threshold);
    }
  }
}

function setText(el, text) {
  if (el.textContent !== text) el.textContent = text;
}
