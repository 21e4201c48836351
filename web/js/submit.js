// Submitting deliveries and acting on one's own (feedback, cancel), and the needs_input
// notices with the dialog that answers them.

import { api } from "./api.js";
import { clearErrors, fieldError, parseJsonField, submitting } from "./forms.js";
import { h, roomLabel, route } from "./util.js";

/**
 * Set up the submit form, my deliveries' actions and the sequence dialog on `page`.
 * Returns `fillRoomSelects(rooms)`, `fillCommands()`, `act(id, call)`,
 * `showPendingNotices()`, `openSequenceDialog(delivery)` and `pickRoom(room)` (the map's clicks).
 */
export function setupSubmit(page) {
  const { $, state } = page;
  let sequenceTarget = null;

  function fillRoomSelects(rooms) {
    const from = $("submit-from");
    const to = $("submit-to");
    const home = $("user-home");
    const option = (r) => h("option", { value: r.name }, `${roomLabel(r.name)}, ${r.colour} door`);
    from.replaceChildren(...rooms.map(option));
    to.replaceChildren(...rooms.map(option));
    home.replaceChildren(h("option", { value: "" }, "none"), ...rooms.map(option));
    const mine = state.me?.home_room;
    if (mine && rooms.some((r) => r.name === mine)) to.value = mine;
    if (from.value === to.value && rooms.length > 1) from.value = rooms.find((r) => r.name !== to.value).name;
  }

  function fillCommands() {
    $("command-list").replaceChildren(...state.library.map((e) => h("option", { value: e.command })));
  }

  // A room clicked on the map fills From, the next one To, and so on.
  let pickNext = "from";

  function pickRoom(room) {
    const select = $(pickNext === "from" ? "submit-from" : "submit-to");
    if (![...select.options].some((o) => o.value === room)) return;
    select.value = room;
    select.dispatchEvent(new Event("change", { bubbles: true }));
    $("submit-pick").textContent =
      pickNext === "from" ? `From: ${roomLabel(room)}. Click another room for To.` : `To: ${roomLabel(room)}.`;
    pickNext = pickNext === "from" ? "to" : "from";
  }

  // Choosing a time selects "at"; typing minutes selects "in".
  $("submit-time").addEventListener("input", () => ($("deadline-at").checked = true));
  $("submit-minutes").addEventListener("input", () => ($("deadline-in").checked = true));

  $("submit-form").addEventListener("submit", (event) => {
    event.preventDefault();
    const form = event.currentTarget;
    submitting(form, async () => {
      const body = {
        command: form.command.value.trim() || "deliver",
        from_room: form.from_room.value,
        to_room: form.to_room.value,
      };
      if (form.deadline_mode.value === "at") {
        body.deadline = deadlineAt(form.time.value);
      } else {
        const minutes = Number(form.minutes.value);
        if (!(minutes > 0)) throw fieldError("due_in_s", "give a number of minutes above 0");
        body.due_in_s = Math.round(minutes * 60);
      }
      const note = form.note.value.trim();
      if (note) body.note = note;
      const delivery = await api.submit(body);
      page.mineView.put(delivery);
      form.note.value = "";
      flash(form.querySelector("[type=submit]"), `Submitted #${delivery.id}`);
      page.refreshQueue.now();
      if (delivery.status === "needs_input") showPendingNotices();
    });
  });

  /** Today at HH:MM local time, or tomorrow when that has passed, as RFC 3339. */
  function deadlineAt(hhmm) {
    if (!/^\d\d:\d\d/.test(hhmm)) throw fieldError("deadline", "choose a time");
    const [hh, mm] = hhmm.split(":").map(Number);
    const at = new Date();
    at.setHours(hh, mm, 0, 0);
    if (at.getTime() <= Date.now()) at.setDate(at.getDate() + 1);
    return at.toISOString();
  }

  /** Feedback or cancel on one of my deliveries; the answer shows at once. */
  async function act(id, call) {
    const errorLine = $("mine-error");
    errorLine.textContent = "";
    page.mineView.setBusy(id, true);
    try {
      page.mineView.put(await call());
    } catch (err) {
      errorLine.textContent = `#${id}: ${err.message}`;
      page.mineView.setBusy(id, false);
    }
    await page.refreshQueue.now();
  }

  function flash(button, text) {
    const original = button.dataset.label ?? button.textContent;
    button.dataset.label = original;
    button.textContent = text;
    setTimeout(() => (button.textContent = original), 1500);
  }

  // needs_input: the notice, and the dialog that answers it

  function showPendingNotices() {
    const waiting = page.mineView.needingInput;
    $("notices").replaceChildren(
      ...waiting.map((d) =>
        h(
          "div",
          { class: "notice", role: "alert", dataset: { id: d.id } },
          h("strong", {}, `#${d.id} needs input: `),
          `there is no library entry for “${d.command}”. Give the module sequence to use.`,
          h("button", { type: "button", class: "btn btn-small btn-primary", onclick: () => openSequenceDialog(d) }, "Give sequence"),
        ),
      ),
    );
  }

  function openSequenceDialog(delivery) {
    sequenceTarget = delivery;
    const dialog = $("sequence-dialog");
    const form = $("sequence-form");
    clearErrors(form);
    $("sequence-message").textContent = `Delivery #${delivery.id} (${delivery.command}, ${route(delivery)}) has no module sequence yet. Start from the deliver entry and adapt it.`;
    const template = state.library.find((e) => e.command === "deliver")?.definition ?? { subtasks: [] };
    form.definition.value = JSON.stringify(template, null, 2);
    dialog.showModal();
    form.definition.focus();
  }

  $("sequence-cancel").addEventListener("click", () => $("sequence-dialog").close());

  $("sequence-form").addEventListener("submit", (event) => {
    event.preventDefault();
    const form = event.currentTarget;
    submitting(form, async () => {
      const definition = parseJsonField(form.definition.value, "definition");
      const delivery = await api.supplySequence(sequenceTarget.id, definition);
      $("sequence-dialog").close();
      page.mineView.put(delivery);
      showPendingNotices();
      state.library = (await api.library()).data;
      fillCommands();
      page.refreshQueue.now();
    });
  });

  return { fillRoomSelects, fillCommands, act, showPendingNotices, openSequenceDialog, pickRoom };
}
