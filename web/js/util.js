// Small helpers shared by the views.

/** Create an element: h("li", {class: "x", dataset: {id: 1}}, "text", child). */
export function h(tag, attrs = {}, ...children) {
  const el = document.createElement(tag);
  for (const [key, value] of Object.entries(attrs)) {
    if (value === undefined || value === null || value === false) continue;
    if (key === "class") el.className = value;
    else if (key === "dataset") Object.assign(el.dataset, value);
    // through the CSSOM: the page's policy refuses inline style attributes
    else if (key === "style") el.style.cssText = value;
    else if (key.startsWith("on")) el.addEventListener(key.slice(2), value);
    else el.setAttribute(key, value === true ? "" : value);
  }
  for (const child of children.flat()) {
    if (child === undefined || child === null || child === false) continue;
    el.append(child instanceof Node ? child : String(child));
  }
  return el;
}

/** Call `fn` at most once per `ms`, trailing: a burst of calls becomes one. */
export function debounce(fn, ms) {
  let timer = null;
  let running = null;
  let again = false;
  const run = async () => {
    timer = null;
    if (running) {
      again = true; // one more pass once the current one ends
      return;
    }
    running = Promise.resolve(fn());
    try {
      await running;
    } finally {
      running = null;
      if (again) {
        again = false;
        schedule();
      }
    }
  };
  const schedule = () => {
    if (timer === null) timer = setTimeout(run, ms);
  };
  schedule.now = () => {
    if (timer !== null) clearTimeout(timer);
    return run();
  };
  return schedule;
}

const timeFormat = new Intl.DateTimeFormat(undefined, { hour: "2-digit", minute: "2-digit", hourCycle: "h23" });
const timeSecondsFormat = new Intl.DateTimeFormat(undefined, {
  hour: "2-digit",
  minute: "2-digit",
  second: "2-digit",
  hourCycle: "h23",
});

export const fmtTime = (iso) => (iso ? timeFormat.format(new Date(iso)) : "—");
export const fmtClock = (iso) => (iso ? timeSecondsFormat.format(new Date(iso)) : "—");

/** "in 4 min", "12 s late": the deadline relative to now. */
export function fmtDue(iso, now = Date.now()) {
  const s = Math.round((new Date(iso).getTime() - now) / 1000);
  const abs = Math.abs(s);
  const span = abs < 90 ? `${abs} s` : abs < 5400 ? `${Math.round(abs / 60)} min` : `${(abs / 3600).toFixed(1)} h`;
  return s >= 0 ? `in ${span}` : `${span} ago`;
}

export const fmtNum = (x, digits = 2) => (typeof x === "number" ? x.toFixed(digits) : "—");

// What people call the rooms (GET /api/rooms' display_name), set once the rooms load.
const roomNames = new Map();

/** Remember each room's display name (`rooms`: [{name, display_name}]). */
export function setRoomNames(rooms) {
  roomNames.clear();
  for (const r of rooms) if (r.display_name) roomNames.set(r.name, r.display_name);
}

/** "room1 (Mail room)": the id with its display name beside it (the id alone if none). */
export function roomLabel(id) {
  const name = roomNames.get(id);
  return name && name.toLowerCase() !== String(id).toLowerCase() ? `${id} (${name})` : String(id);
}

export const route = (item) => `${item.from_room ? roomLabel(item.from_room) : "here"} → ${roomLabel(item.to_room)}`;

// Door colours from the world file, as CSS colours readable on the light map.
const COLOURS = { red: "#d7263d", green: "#1f9d55", blue: "#1e5fd9", yellow: "#f2b705", black: "#000000" };
export const cssColour = (name) => COLOURS[name] ?? name;

/**
 * A list whose rows are kept by key: a refresh touches only rows whose signature
 * changed and moves rows only when the order changed, so a 200-item queue refreshed
 * several times a second stays cheap, and open rows and focus survive.
 */
export class KeyedList {
  /**
   * @param {HTMLElement} container
   * @param {{key: (item) => string, signature: (item) => string, render: (item, el?) => HTMLElement}} spec
   *   `render` fills `el` (the row's existing element) in place, or builds a new one.
   */
  constructor(container, { key, signature, render }) {
    this.container = container;
    this.key = key;
    this.signature = signature;
    this.render = render;
    this.rows = new Map();
  }

  update(items) {
    const focusKey = document.activeElement?.dataset?.focusKey;
    const seen = new Set();
    let previous = null;
    for (const item of items) {
      const k = this.key(item);
      seen.add(k);
      const sig = this.signature(item);
      let row = this.rows.get(k);
      if (!row) {
        row = { el: this.render(item), sig };
        this.rows.set(k, row);
      } else if (row.sig !== sig) {
        this.render(item, row.el);
        row.sig = sig;
      }
      const expected = previous ? previous.nextSibling : this.container.firstChild;
      if (expected !== row.el) this.container.insertBefore(row.el, expected);
      previous = row.el;
    }
    for (const [k, row] of this.rows) {
      if (!seen.has(k)) {
        row.el.remove();
        this.rows.delete(k);
      }
    }
    // A re-rendered row replaces its buttons; give focus back to the same control.
    if (focusKey && document.activeElement === document.body) {
      this.container.querySelector(`[data-focus-key="${CSS.escape(focusKey)}"]`)?.focus();
    }
  }

  /** Force `key`'s row to re-render at the next update. */
  touch(key) {
    const row = this.rows.get(key);
    if (row) row.sig = "";
  }
}
