// The dashboard: wires the API, the live feed and the views together.

import { api, token, whenUnauthorised } from "./api.js";
import { clearErrors, parseJsonField, showErrors, submitting } from "./forms.js";
import { LiveFeed } from "./live.js";
import { OfficeMap, routeOf } from "./map.js";
import { MineView } from "./mine.js";
import { eventSummary, QueueView } from "./queue.js";
import { RobotPanel } from "./robot.js";
import { debounce, fmtClock, h, route } from "./util.js";

const $ = (id) => document.getElementById(id);
const LOG_MAX = 150;
const HISTORY_MAX = 40; // events kept per delivery for the "why" panels

/** Everything the page knows; exposed as window.errand for inspection and tests. */
const state = {
  me: null,
  world: null,
  rooms: [],
  queue: [],
  library: [],
  robots: new Map(), // id -> latest telemetry
  history: new Map(), // delivery id -> [{kind, at, data}]
  activeDelivery: null, // the delivery the robot is working on
  speed: null,
  live: "offline",
};

const officeMap = new OfficeMap($("map"), { onDoorClick: (room) => toggleDoor(room) });
const robotPanel = new RobotPanel();
robotPanel.describeTask = (id) => {
  const item = id && state.queue.find((q) => q.id === id);
  return item ? `#${id} ${route(item)}${item.mine ? " (yours)" : ""}` : id ? `#${id}` : "idle";
};
const queueView = new QueueView($("queue-list"), {
  history: (id) => state.history.get(id) ?? [],
  loadDetail: (id) => (mayRead(id) ? api.delivery(id).catch(() => null) : Promise.resolve(null)),
});
const mineView = new MineView($("mine-list"), {
  onFeedback: (id, kind) => act(id, () => api.feedback(id, kind)),
  onCancel: (id) => act(id, () => api.cancel(id)),
  onSequence: (item) => openSequenceDialog(item),
});

window.errand = { state, map: officeMap, queue: queueView, mine: mineView };

// ---------------------------------------------------------------------------------------
// Signing in and out

whenUnauthorised(() => signedOut());

$("signin-form").addEventListener("submit", (event) => {
  event.preventDefault();
  const form = event.currentTarget;
  submitting(form, async () => {
    const username = form.username.value.trim();
    const password = form.password.value;
    if (!username || !password) {
      const missing = [];
      if (!username) missing.push({ loc: ["body", "username"], msg: "enter your user name" });
      if (!password) missing.push({ loc: ["body", "password"], msg: "enter your password" });
      throw Object.assign(new Error("missing"), { detail: missing });
    }
    const answer = await api.signIn(username, password);
    token.set(answer.access_token);
    form.reset();
    await start();
  });
});

$("sign-out").addEventListener("click", async () => {
  await api.signOut().catch(() => {});
  signedOut();
});

function signedOut() {
  token.clear();
  // A fresh page is the simplest way to drop every bit of the previous user's data.
  window.location.reload();
}

async function boot() {
  if (!token.get()) {
    showSignIn();
    return;
  }
  try {
    await start();
  } catch {
    token.clear();
    showSignIn();
  }
}

function showSignIn() {
  $("main").hidden = true;
  $("whoami").hidden = true;
  $("signin-view").hidden = false;
  $("signin-username").focus();
}

const feed = new LiveFeed(
  () => token.get(),
  {
    queue: onQueueEvent,
    robot: onRobot,
    world: onWorld,
    notice: onNotice,
  },
  {
    onState: (s) => {
      state.live = s;
      const el = $("live-status");
      el.dataset.state = s;
      el.textContent = { connecting: "connecting…", live: "live", reconnecting: "reconnecting…", offline: "offline" }[s];
    },
    // After a reconnect, anything may have changed (world events are not replayed).
    onOpen: () => {
      refreshQueue();
      refreshMine();
      refreshRooms();
    },
    onRejected: async () => {
      try {
        await api.me();
        return true; // the token is fine: the stream failed for another reason
      } catch {
        return false; // api.me() has signed us out on a 401
      }
    },
  },
);

async function start() {
  const [me, world, rooms, library, robots, speed] = await Promise.all([
    api.me(),
    api.world(),
    api.rooms(),
    api.library(),
    api.robots(),
    api.speed(),
  ]);
  state.me = me;
  state.world = world;
  state.library = library.data;
  state.speed = speed.speed;
  $("signin-view").hidden = true;
  $("main").hidden = false;
  $("whoami").hidden = false;
  $("whoami-name").textContent = me.username;
  $("whoami-role").textContent = me.role;
  document.body.dataset.role = me.role;

  officeMap.setWorld(world);
  setRooms(rooms.data);
  fillRoomSelects(rooms.data);
  fillCommands();
  for (const r of robots.data) onRobot({ ...r, robot_id: r.id });

  const operator = me.role === "operator";
  $("ops").hidden = !operator;
  officeMap.setDoorsClickable(operator);
  $("map-hint").textContent = operator
    ? "Click a door to open or close it. Black means closed."
    : "Doors show their room's colour; black means closed.";
  if (operator) {
    showSpeed(state.speed);
    fillLibraryEditor();
  }
  await Promise.all([refreshQueue.now(), refreshMine.now()]);
  feed.start();
}

// ---------------------------------------------------------------------------------------
// Data refreshes (debounced: a burst of queue events becomes one request)

const refreshQueue = debounce(async () => {
  try {
    const answer = await api.queue();
    state.queue = answer.data;
    queueView.setItems(answer.data);
    mineView.applyQueue(answer.data);
    $("queue-count").textContent = `${answer.count} open`;
    $("queue-empty").hidden = answer.count > 0;
    await updateActive();
  } catch {
    /* shown by the live status; the next event retries */
  }
}, 200);

const refreshMine = debounce(async () => {
  try {
    const answer = await api.myDeliveries();
    mineView.setAll(answer.data);
    showPendingNotices();
  } catch {
    /* as above */
  }
}, 250);

async function refreshRooms() {
  try {
    setRooms((await api.rooms()).data);
  } catch {
    /* as above */
  }
}

function setRooms(rooms) {
  state.rooms = rooms;
  for (const room of rooms) officeMap.setDoor(room.name, room.door_open);
  renderDoorButtons();
}

/** Operators read every delivery; members their own. */
function mayRead(id) {
  return state.me?.role === "operator" || mineView.items.has(id) || state.queue.some((q) => q.id === id && q.mine);
}

// ---------------------------------------------------------------------------------------
// Live events

function onQueueEvent(event) {
  const id = event.delivery_id;
  if (id != null) {
    const list = state.history.get(id) ?? [];
    list.push(event);
    if (list.length > HISTORY_MAX) list.shift();
    state.history.set(id, list);
    if (queueView.expanded.has(id)) queueView.refreshRow(id);
  }
  log("queue", id != null ? `#${id} ${event.kind}` : event.kind.replaceAll("_", " "), eventSummary(event.data), event.at);
  refreshQueue();
  if (id == null || mineView.items.has(id)) refreshMine();
}

function onRobot(t) {
  const id = t.robot_id ?? t.id;
  const previous = state.robots.get(id);
  state.robots.set(id, t);
  officeMap.updateRobot(t);
  // One robot in the panel: the first one seen (the office has one by default).
  if (id !== state.robots.keys().next().value) return;
  robotPanel.update(t);
  if (previous && previous.module !== t.module && t.module) log("robot", `${id}: ${t.module.replaceAll("_", " ")}`, t.delivery_id ? `for #${t.delivery_id}` : "", t.at);
  if (previous?.delivery_id !== t.delivery_id) updateActive();
  else if (previous?.module !== t.module) markCurrentModule(t.module);
}

function onWorld(w) {
  if (w.type === "door") {
    officeMap.setDoor(w.room, w.open);
    const room = state.rooms.find((r) => r.name === w.room);
    if (room) room.door_open = w.open;
    renderDoorButtons();
    log("world", `${w.room} door ${w.open ? "opened" : "closed"}`, "", w.at);
  } else if (w.type === "speed") {
    state.speed = w.speed;
    showSpeed(w.speed);
    log("world", `speed ${w.speed === 0 ? "max" : `${w.speed}×`}`, "", w.at);
  }
}

function onNotice(n) {
  if (n.type === "needs_input") {
    log("notice", `#${n.delivery_id} needs input`, n.message ?? "");
    refreshMine.now().then(showPendingNotices);
  }
}

// ---------------------------------------------------------------------------------------
// The active delivery's route on the map and in the robot panel

let routeFor = null;

async function updateActive() {
  const robot = state.robots.values().next().value;
  const active =
    (robot?.delivery_id && state.queue.find((q) => q.id === robot.delivery_id)) ||
    state.queue.find((q) => q.dispatch === "in_progress") ||
    null;
  state.activeDelivery = active?.id ?? null;
  if (!active) {
    routeFor = null;
    officeMap.setRoute([]);
    robotPanel.setRoute([]);
    return;
  }
  let sequence = null;
  if (mayRead(active.id)) {
    const detail = await api.delivery(active.id).catch(() => null);
    sequence = detail?.sequence ?? null;
  }
  // Others' deliveries: the route from the library entry, rooms filled in.
  sequence ??= sequenceFromLibrary(active);
  routeFor = active.id;
  const modules = sequence.flatMap((s) => s.modules);
  officeMap.setRoute(routeOf(sequence, state.world, robot?.true_room));
  robotPanel.setRoute(modules);
  if (!sequence.some((s) => s.modules.some((m) => m.state === "current"))) markCurrentModule(robot?.module);
}

function sequenceFromLibrary(item) {
  const entry = state.library.find((e) => e.command === item.command);
  const fill = (v) => (v === "$from" ? item.from_room : v === "$to" ? item.to_room : v);
  return (entry?.definition?.subtasks ?? []).map((s) => ({
    name: s.name,
    modules: s.modules.map((m) => ({
      module: m.module,
      params: Object.fromEntries(Object.entries(m.params ?? {}).map(([k, v]) => [k, fill(v)])),
      state: "pending",
    })),
  }));
}

/** Without the full record, mark the module the robot reports as the current one. */
function markCurrentModule(module) {
  if (!routeFor || !module) return;
  const steps = $("robot-route").children;
  let found = false;
  for (const li of steps) {
    const isIt = !found && li.textContent.includes(module.replaceAll("_", " ")) && !li.classList.contains("rs-done");
    li.classList.toggle("rs-current", isIt);
    found ||= isIt;
  }
}

// ---------------------------------------------------------------------------------------
// Submitting and acting on deliveries

function fillRoomSelects(rooms) {
  const from = $("submit-from");
  const to = $("submit-to");
  const home = $("user-home");
  const option = (r) => h("option", { value: r.name }, `${r.name} (${r.colour})`);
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
    mineView.put(delivery);
    form.note.value = "";
    flash(form.querySelector("[type=submit]"), `Submitted #${delivery.id}`);
    refreshQueue.now();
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

function fieldError(field, msg) {
  return Object.assign(new Error(msg), { detail: [{ loc: ["body", field], msg, type: "value_error" }] });
}

/** Feedback or cancel on one of my deliveries; the answer shows at once. */
async function act(id, call) {
  const errorLine = $("mine-error");
  errorLine.textContent = "";
  mineView.setBusy(id, true);
  try {
    mineView.put(await call());
  } catch (err) {
    errorLine.textContent = `#${id}: ${err.message}`;
    mineView.setBusy(id, false);
  }
  await refreshQueue.now();
}

function flash(button, text) {
  const original = button.dataset.label ?? button.textContent;
  button.dataset.label = original;
  button.textContent = text;
  setTimeout(() => (button.textContent = original), 1500);
}

// ---------------------------------------------------------------------------------------
// needs_input: the notice and the dialog that answers it

function showPendingNotices() {
  const waiting = mineView.needingInput;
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

let sequenceTarget = null;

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
    mineView.put(delivery);
    showPendingNotices();
    state.library = (await api.library()).data;
    fillCommands();
    refreshQueue.now();
  });
});

// ---------------------------------------------------------------------------------------
// Operators: doors, speed, users, library

function renderDoorButtons() {
  if (state.me?.role !== "operator") return;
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
  if (state.me?.role !== "operator") return;
  const current = state.rooms.find((r) => r.name === room);
  if (!current) return;
  $("door-error").textContent = "";
  try {
    const answer = await api.setDoor(room, !current.door_open);
    current.door_open = answer.door_open;
    officeMap.setDoor(room, answer.door_open);
    const focused = document.activeElement?.dataset?.focusKey;
    renderDoorButtons();
    if (focused) document.querySelector(`[data-focus-key="${focused}"]`)?.focus();
  } catch (err) {
    $("door-error").textContent = err.message;
  }
}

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
  });
});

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
    fillCommands();
    fillLibraryEditor(command);
    form.reason.value = "";
    $("library-ok").textContent = `Saved ${entry.command} version ${entry.version}.`;
  });
});

// ---------------------------------------------------------------------------------------
// The event log

function log(kind, text, detail, at) {
  const list = $("log");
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

boot();
