// Operators' panels: doors (also clickable on the map), the simulation speed, new users
// and the behaviour library editor.

import { api } from "./api.js";
import { clearErrors, fieldError, parseJsonField, showErrors, submitting } from "./forms.js";
import { h } from "./util.js";

/**
 * Set up the operators' panels on `page`. Returns `renderDoorButtons()`,
 * `toggleDoor(room)`, `showSpeed(speed)` and `fillLibraryEditor(selected?)`.
 */
export function setupOperator(page) {
  const { $, state } = page;
  const isOperator = () => state.me?.role === "operator";

  // Doors

  function renderDoorButtons() {
    if (!isOperator()) return;
    $("door-buttons").replaceChildren(
      ...state.rooms.map((r) =>
        h(
          "button",
          {
            type: "button",
            class: "btn btn-small door-btn",
            "aria-pressed": String(!r.door_open),
            dataset: { room: r.name, focusKey: `door-${r.name}` },
            style: `--door:${r.door_open ? "var(--door-" + r.colour + ", " + r.colour + ")" : "#000"}`,
            onclick: () => toggleDoor(r.name),
          },
          h("span", { class: "door-swatch", "aria-hidden": "true" }),
          `${r.door_open ? "Close" : "Open"} ${r.name}`,
        ),
      ),
    );
  }

  async function toggleDoor(room) {
    if (!isOperator()) return;
    const current = state.rooms.find((r) => r.name === room);
    if (!current) return;
    $("door-error").textContent = "";
    try {
      const answer = await api.setDoor(room, !current.door_open);
      current.door_open = answer.door_open;
      page.map.setDoor(room, answer.door_open);
      const focused = document.activeElement?.dataset?.focusKey;
      renderDoorButtons();
      if (focused) document.querySelector(`[data-focus-key="${focused}"]`)?.focus();
    } catch (err) {
      $("door-error").textContent = err.message;
    }
  }

  // Speed

  function showSpeed(speed) {
    $("speed-input").value = String(speed);
    for (const b of document.querySelectorAll("[data-speed]")) b.setAttribute("aria-pressed", String(Number(b.dataset.speed) === speed));
  }

  async function setSpeed(value) {
    const form = $("speed-form");
    await submitting(form, async () => {
      const answer = await api.setSpeed(value);
      state.speed = answer.speed;
      showSpeed(answer.speed);
    });
  }

  for (const b of document.querySelectorAll("[data-speed]")) b.addEventListener("click", () => setSpeed(Number(b.dataset.speed)));

  $("speed-form").addEventListener("submit", (event) => {
    event.preventDefault();
    const raw = $("speed-input").value;
    if (raw === "" || Number.isNaN(Number(raw))) {
      showErrors(event.currentTarget, fieldError("speed", "give a number from 0 to 100"));
      return;
    }
    setSpeed(Number(raw));
  });

  // Users

  $("user-form").addEventListener("submit", (event) => {
    event.preventDefault();
    const form = event.currentTarget;
    $("user-ok").textContent = "";
    submitting(form, async () => {
      const body = { username: form.username.value.trim(), password: form.password.value, role: form.role.value };
      if (form.home_room.value) body.home_room = form.home_room.value;
      const user = await api.addUser(body);
      form.reset();
      $("user-ok").textContent = `Added ${user.username} (${user.role}).`;
      page.refreshUsers();
    });
  });

  // The behaviour library

  function fillLibraryEditor(selected) {
    const select = $("library-command");
    const current = selected ?? select.value ?? "";
    select.replaceChildren(...state.library.map((e) => h("option", { value: e.command }, e.command)));
    if (current && state.library.some((e) => e.command === current)) select.value = current;
    showLibraryEntry();
  }

  function showLibraryEntry() {
    const entry = state.library.find((e) => e.command === $("library-command").value);
    if (!entry) return;
    $("library-definition").value = JSON.stringify(entry.definition, null, 2);
    $("library-version").textContent = `version ${entry.version}${entry.reason ? ` — ${entry.reason}` : ""}`;
    clearErrors($("library-form"));
    $("library-ok").textContent = "";
  }

  $("library-command").addEventListener("change", showLibraryEntry);

  $("library-form").addEventListener("submit", (event) => {
    event.preventDefault();
    const form = event.currentTarget;
    $("library-ok").textContent = "";
    submitting(form, async () => {
      const definition = parseJsonField(form.definition.value, "definition");
      const command = form.command.value;
      const entry = await api.putLibrary(command, definition, form.reason.value.trim() || null);
      state.library = (await api.library()).data;
      page.fillCommands();
      fillLibraryEditor(command);
      form.reason.value = "";
      $("library-ok").textContent = `Saved ${entry.command} version ${entry.version}.`;
    });
  });

  return { renderDoorButtons, toggleDoor, showSpeed, fillLibraryEditor };
}
