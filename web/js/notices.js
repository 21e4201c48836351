// Notices about deliveries (picked up, delivered, failed, held up at a door, at risk):
// a toast on the page and, if the user allowed it, a browser notification.

import { h } from "./util.js";

const TOAST_MS = 8000;
const TOASTS_MAX = 4;
const TONE = { delivered: "ok", picked_up: "info", failed: "bad", stalled: "warn", at_risk: "warn" };

/** Set up notices on `page`. Returns `notify(notice)` for the live feed. */
export function setupNotices(page) {
  const { $ } = page;
  const box = $("toasts");
  const allow = $("notify-allow");
  const supported = typeof Notification !== "undefined";

  function showAllow() {
    allow.hidden = !supported || Notification.permission !== "default";
  }
  allow.addEventListener("click", async () => {
    await Notification.requestPermission();
    showAllow();
  });
  showAllow();

  function notify(n) {
    const toast = h(
      "div",
      { class: `toast toast-${TONE[n.type] ?? "info"}`, role: "status", dataset: { type: n.type, id: n.delivery_id } },
      h("span", { class: "toast-text" }, n.message),
      h("button", { type: "button", class: "btn btn-small btn-quiet", "aria-label": "Dismiss", onclick: () => toast.remove() }, "×"),
    );
    box.prepend(toast);
    while (box.childElementCount > TOASTS_MAX) box.lastElementChild.remove();
    setTimeout(() => toast.remove(), TOAST_MS);
    page.log("notice", n.message);
    if (supported && Notification.permission === "granted") {
      try {
        new Notification("Errand", { body: n.message, tag: `errand-${n.delivery_id}-${n.type}` });
      } catch {
        /* some browsers allow notifications only from a service worker: the toast stays */
      }
    }
  }

  return { notify };
}
