// The live feed: what each kind of server event (queue, robot, world, notice) changes on
// the page, and the connection status in the top bar.

import { api, token } from "./api.js";
import { LiveFeed } from "./live.js";
import { eventSummary } from "./queue.js";

const HISTORY_MAX = 40; // events kept per delivery for the "why" panels
const loggedModule = new Map(); // robot id -> the module its last log line named
const STATUS_TEXT = { connecting: "connecting…", live: "live", reconnecting: "reconnecting…", offline: "offline" };

/** Set up the live feed of `page`; returns `feed` (start it once signed in) and `onRobot`. */
export function setupFeed(page) {
  const { $, state } = page;

  function onQueueEvent(event) {
    const id = event.delivery_id;
    if (id != null) {
      const list = state.history.get(id) ?? [];
      list.push(event);
      if (list.length > HISTORY_MAX) list.shift();
      state.history.set(id, list);
      if (page.queueView.expanded.has(id)) page.queueView.refreshRow(id);
    }
    page.log("queue", id != null ? `#${id} ${event.kind}` : event.kind.replaceAll("_", " "), eventSummary(event.data), event.at);
    page.refreshQueue();
    // a submission may be mine from another tab or client: the list is asked again
    if (id == null || page.mineView.items.has(id) || event.kind === "submitted") page.refreshMine();
  }

  function onRobot(t) {
    const id = t.robot_id ?? t.id;
    const previous = state.robots.get(id);
    state.robots.set(id, t);
    page.map.updateRobot(t);
    page.robotPanel.offer(id);
    if (previous?.delivery_id !== t.delivery_id) page.updateActive();
    // The panel shows the robot chosen in its selector (the first one seen by default).
    if (id !== page.robotPanel.selected) return;
    page.robotPanel.update(t);
    // One line when the module at work changes; the obstacle reflex, which takes the
    // wheels for a few steps at a time, is not a change of work.
    if (t.module && !state.modules.get(t.module)?.reflex && t.module !== loggedModule.get(id)) {
      if (loggedModule.has(id)) page.log("robot", `${id}: ${t.module.replaceAll("_", " ")}`, t.delivery_id ? `for #${t.delivery_id}` : "", t.at);
      loggedModule.set(id, t.module);
    } else if (!t.module && t.status === "parked") {
      loggedModule.set(id, null);
    }
    if (previous?.delivery_id === t.delivery_id && previous?.module !== t.module) page.markCurrentModule(t.module);
  }

  function onWorld(w) {
    if (w.type === "door") {
      page.map.setDoor(w.room, w.open);
      const room = state.rooms.find((r) => r.name === w.room);
      if (room) room.door_open = w.open;
      page.renderDoorButtons();
      page.log("world", `${w.room} door ${w.open ? "opened" : "closed"}`, "", w.at);
    } else if (w.type === "speed") {
      state.speed = w.speed;
      page.showSpeed(w.speed);
      page.log("world", `speed ${w.speed === 0 ? "max" : `${w.speed}×`}`, "", w.at);
    }
  }

  function onNotice(n) {
    if (n.type === "needs_input") {
      page.log("notice", `#${n.delivery_id} needs input`, n.message ?? "");
      page.refreshMine.now().then(page.showPendingNotices);
    } else if (n.message) {
      page.notify(n);
    }
  }

  const feed = new LiveFeed(
    () => token.get(),
    { queue: onQueueEvent, robot: onRobot, world: onWorld, notice: onNotice },
    {
      onState: (s) => {
        state.live = s;
        const el = $("live-status");
        el.dataset.state = s;
        el.textContent = STATUS_TEXT[s];
      },
      // After a reconnect, anything may have changed (world events are not replayed).
      onOpen: () => {
        page.refreshQueue();
        page.refreshMine();
        page.refreshRooms();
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

  return { feed, onRobot };
}
