// The event log: queue, robot, world and notice lines, newest first, at most LOG_MAX;
// the kind selector shows one kind only.

import { fmtClock, h } from "./util.js";

const LOG_MAX = 150;

/** Set up the log of `page`; returns `log(kind, text, detail?, at?)` for the other parts. */
export function setupLog(page) {
  const list = page.$("log");
  const filter = page.$("log-filter");
  filter.addEventListener("change", () => (list.dataset.filter = filter.value));

  function log(kind, text, detail, at) {
    const time = at ?? new Date().toISOString();
    list.prepend(
      h(
        "li",
        { class: `log-${kind}` },
        h("time", { datetime: time }, fmtClock(time)),
        h("span", { class: "log-kind" }, kind),
        h("span", { class: "log-text" }, text, detail ? h("span", { class: "muted" }, ` ${detail}`) : null),
      ),
    );
    while (list.childElementCount > LOG_MAX) list.lastElementChild.remove();
  }

  return { log };
}
