// Signing in and out, and loading what a signed-in page shows.

import { api, token, whenUnauthorised } from "./api.js";
import { submitting } from "./forms.js";

/**
 * Set up signing in and out on `page`. Returns `boot()` (show the dashboard for a held
 * token, else the sign-in form) and `start()` (load everything for the signed-in user).
 */
export function setupSession(page) {
  const { $, state } = page;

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

  async function start() {
    const [me, world, rooms, library, modules, robots, speed] = await Promise.all([
      api.me(),
      api.world(),
      api.rooms(),
      api.library(),
      api.modules(),
      api.robots(),
      api.speed(),
    ]);
    state.me = me;
    state.world = world;
    state.library = library.data;
    state.modules = new Map(modules.data.map((m) => [m.name, m]));
    state.speed = speed.speed;
    $("signin-view").hidden = true;
    $("main").hidden = false;
    $("whoami").hidden = false;
    $("whoami-name").textContent = me.username;
    $("whoami-role").textContent = me.role;
    document.body.dataset.role = me.role;

    page.map.setWorld(world);
    page.setRooms(rooms.data);
    page.fillRoomSelects(rooms.data);
    page.fillHistoryRooms(rooms.data);
    page.fillCommands();
    for (const r of robots.data) page.onRobot({ ...r, robot_id: r.id });

    const operator = me.role === "operator";
    $("ops").hidden = !operator;
    page.map.setDoorsClickable(operator);
    $("map-hint").textContent = operator
      ? "Click a door to open or close it (black: closed), a room to pick it for a delivery."
      : "Doors show their room's colour (black: closed). Click a room to pick it.";
    if (operator) {
      page.showSpeed(state.speed);
      page.fillLibraryEditor();
      page.refreshUsers();
    }
    await Promise.all([page.refreshQueue.now(), page.refreshMine.now(), page.refreshHistory(), page.refreshStats()]);
    page.feed.start();
  }

  return { boot, start };
}
