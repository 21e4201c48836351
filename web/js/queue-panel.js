// The live queue and "my deliveries" kept fresh (debounced: a burst of queue events
// becomes one request), the rooms' doors, and each robot's active delivery: its route on
// the map, and the chosen robot's in the robot panel.

import { api } from "./api.js";
import { routeOf } from "./map.js";
import { debounce, setRoomNames } from "./util.js";

/**
 * Set up the queue's data on `page`. Returns `refreshQueue` and `refreshMine` (debounced;
 * `.now()` at once), `refreshRooms`, `setRooms`, `mayRead(id)`, `updateActive()` and
 * `markCurrentModule(module)`.
 */
export function setupQueuePanel(page) {
  const { $, state } = page;
  const routes = new Map(); // "command@version from to" -> sequence, from the server
  let routeFor = null; // the delivery whose route is shown

  const refreshQueue = debounce(async () => {
    try {
      const answer = await api.queue();
      state.queue = answer.data;
      page.queueView.setItems(answer.data);
      page.mineView.applyQueue(answer.data);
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
      page.mineView.setAll(answer.data);
      page.showPendingNotices();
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
    setRoomNames(rooms);
    for (const room of rooms) page.map.setDoor(room.name, room.door_open);
    page.renderDoorButtons();
  }

  /** Operators read every delivery; members their own. */
  function mayRead(id) {
    return state.me?.role === "operator" || page.mineView.items.has(id) || state.queue.some((q) => q.id === id && q.mine);
  }

  /** Each robot's active delivery: its route on the map; the chosen robot's in the panel. */
  async function updateActive() {
    const robots = [...state.robots.values()];
    const selected = page.robotPanel.selected;
    let shown = false;
    for (const robot of robots.length ? robots : [null]) {
      const id = robot ? (robot.robot_id ?? robot.id) : "";
      const active =
        (robot?.delivery_id && state.queue.find((q) => q.id === robot.delivery_id)) ||
        state.queue.find((q) => q.dispatch === "in_progress" && (robots.length <= 1 || q.robot_id === id)) ||
        null;
      const sequence = active ? await sequenceOf(active) : null;
      page.map.setRoute(sequence ? routeOf(sequence, state.world, robot?.true_room, state.modules) : [], id);
      if (id !== (selected ?? "")) continue;
      shown = true;
      state.activeDelivery = active?.id ?? null;
      routeFor = active?.id ?? null;
      const modules = sequence ? sequence.flatMap((s) => s.modules) : [];
      page.robotPanel.setRoute(modules);
      if (sequence && !sequence.some((s) => s.modules.some((m) => m.state === "current"))) markCurrentModule(robot?.module);
    }
    if (!shown) {
      state.activeDelivery = null;
      routeFor = null;
      page.robotPanel.setRoute([]);
    }
  }

  async function sequenceOf(active) {
    let sequence = null;
    if (mayRead(active.id)) {
      const detail = await api.delivery(active.id).catch(() => null);
      sequence = detail?.sequence ?? null;
    }
    // Others' deliveries: what their command runs for their rooms, as the server expands it.
    return sequence ?? (await libraryRoute(active));
  }

  async function libraryRoute(item) {
    const version = state.library.find((e) => e.command === item.command)?.version;
    const key = `${item.command}@${version} ${item.from_room} ${item.to_room}`;
    if (!routes.has(key)) {
      const answer = await api.librarySequence(item.command, item.from_room, item.to_room).catch(() => null);
      if (!answer) return []; // no entry yet (needs input), or the service is away
      routes.set(key, answer.sequence);
    }
    return routes.get(key);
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

  // Choosing another robot in the panel shows its state and its delivery's modules.
  page.robotPanel.onSelect = (id) => {
    page.robotPanel.select(id, state.robots.get(id));
    updateActive();
  };

  return { refreshQueue, refreshMine, refreshRooms, setRooms, mayRead, updateActive, markCurrentModule };
}
