// The dashboard: builds the page's state and views, then sets up its parts, each in its
// own module — session (sign in/out), feed (live events), queue-panel (refreshes and the
// active route), submit (new deliveries, my actions, needs_input), operator (doors,
// speed, users, library), history (filters, CSV), account (password, users), notices
// (toasts, browser notifications) and log. The parts call each other only through `page`.

import { setupAccount } from "./account.js";
import { api } from "./api.js";
import { setupFeed } from "./feed.js";
import { clearErrorsOnLaterActions } from "./forms.js";
import { setupHistory } from "./history.js";
import { setupNotices } from "./notices.js";
import { setupLog } from "./log.js";
import { OfficeMap } from "./map.js";
import { MineView } from "./mine.js";
import { setupOperator } from "./operator.js";
import { setupQueuePanel } from "./queue-panel.js";
import { QueueView } from "./queue.js";
import { RobotPanel } from "./robot.js";
import { setupSession } from "./session.js";
import { setupStats } from "./stats.js";
import { setupSubmit } from "./submit.js";
import { route } from "./util.js";

/** Everything the page knows; exposed as window.errand for inspection and tests. */
const state = {
  me: null,
  world: null,
  rooms: [],
  queue: [],
  library: [],
  modules: new Map(), // module name -> its catalogue entry (GET /api/modules)
  robots: new Map(), // id -> latest telemetry
  history: new Map(), // delivery id -> [{kind, at, data}]
  activeDelivery: null, // the delivery the robot is working on
  speed: null,
  live: "offline",
};

/** The page: its state, its views, and (once set up) every part's functions. */
const page = { state, $: (id) => document.getElementById(id) };

page.map = new OfficeMap(page.$("map"), {
  onDoorClick: (room) => page.toggleDoor(room),
  onRoomClick: (room) => page.pickRoom(room),
});
page.robotPanel = new RobotPanel();
page.robotPanel.describeTask = (id) => {
  const item = id && state.queue.find((q) => q.id === id);
  return item ? `#${id} ${route(item)}${item.mine ? " (yours)" : ""}` : id ? `#${id}` : "idle";
};
page.queueView = new QueueView(page.$("queue-list"), {
  history: (id) => state.history.get(id) ?? [],
  loadDetail: (id) => (page.mayRead(id) ? api.delivery(id).catch(() => null) : Promise.resolve(null)),
});
page.mineView = new MineView(page.$("mine-list"), {
  onFeedback: (id, kind) => page.act(id, () => api.feedback(id, kind)),
  onCancel: (id) => page.act(id, () => api.cancel(id)),
  onSequence: (item) => page.openSequenceDialog(item),
});

for (const setup of [setupLog, setupQueuePanel, setupSubmit, setupOperator, setupHistory, setupStats, setupAccount, setupNotices, setupFeed, setupSession]) {
  Object.assign(page, setup(page));
}

clearErrorsOnLaterActions();

window.errand = { state, map: page.map, queue: page.queueView, mine: page.mineView };

page.boot();
