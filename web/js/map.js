// The live office map: a canvas drawn from GET /api/world (mm, y up).
//
// Two layers: the static one (rooms, labels, lights, walls) is drawn once per world or
// size change into an offscreen canvas; every frame copies it and draws what moves
// (doors, objects, each robot's route and trail, and the robots) on top. Every robot has
// its own colour (colours.js) and its id beside it. Frames are requested only when
// something changed, so an idle map costs nothing.

import { robotColour, withAlpha } from "./colours.js";
import { cssColour } from "./util.js";

const PAD = 14; // px around the office
const TRAIL_MAX = 500; // points per robot
const TRAIL_MIN_STEP_MM = 3; // skip telemetry that barely moved
const TWEEN_MS = 110; // telemetry comes at ≤ 10 Hz; glide between samples
const DOOR_HIT_MM = 45;

const INK = {
  room: "#f7f8fb",
  corridor: "#e9edf3",
  wall: "#4a5568",
  label: "#2d3748",
  route: "#d9480f",
  object: "#8a5a00",
  held: "#6b46c1",
};

export class OfficeMap {
  /**
   * @param {HTMLCanvasElement} canvas
   * @param {{onDoorClick?: (room: string) => void, onRoomClick?: (room: string) => void}} options
   *   a click on a door (operators, when doors are clickable) or else inside a room
   */
  constructor(canvas, { onDoorClick, onRoomClick } = {}) {
    this.canvas = canvas;
    this.ctx = canvas.getContext("2d");
    this.world = null;
    this.doors = new Map(); // room -> {colour, a, b, open}
    this.robots = new Map(); // id -> {id, colour, target, from, shown, t0, trail, objects}
    this.routes = new Map(); // robot id (or "" when unknown) -> [{x, y, label, state}]
    this.doorsClickable = false;
    this.onDoorClick = onDoorClick ?? (() => {});
    this.onRoomClick = onRoomClick ?? (() => {});
    this.staticLayer = document.createElement("canvas");
    this.scale = 1;
    this.frameRequested = false;

    canvas.addEventListener("click", (e) => this.#click(e));
    canvas.addEventListener("mousemove", (e) => {
      canvas.style.cursor = (this.doorsClickable && this.#doorAt(e)) || this.#roomAt(e) ? "pointer" : "";
    });
    new ResizeObserver(() => this.#resize()).observe(canvas.parentElement);
  }

  setWorld(world) {
    this.world = world;
    this.doors = new Map(world.doors.map((d) => [d.room, { ...d }]));
    this.#resize();
  }

  setDoor(room, open) {
    const door = this.doors.get(room);
    if (!door || door.open === open) return;
    door.open = open;
    this.invalidate();
  }

  /** A robot telemetry event (or a GET /api/robots entry with a pose). */
  updateRobot(t) {
    if (!t.pose) return;
    const id = t.robot_id ?? t.id;
    const now = performance.now();
    let r = this.robots.get(id);
    if (!r) {
      r = { id, colour: robotColour(id), target: t.pose, from: t.pose, shown: { ...t.pose }, t0: now, trail: [], objects: null };
      this.robots.set(id, r);
      this.canvas.dataset.robots = [...this.robots.keys()].join(" ");
    } else {
      r.from = { ...r.shown };
      r.target = t.pose;
      r.t0 = now;
    }
    const last = r.trail[r.trail.length - 1];
    if (!last || Math.hypot(last.x - t.pose.x, last.y - t.pose.y) >= TRAIL_MIN_STEP_MM) {
      r.trail.push({ x: t.pose.x, y: t.pose.y });
      if (r.trail.length > TRAIL_MAX) r.trail.splice(0, r.trail.length - TRAIL_MAX);
    }
    if (Array.isArray(t.objects)) {
      r.objects = t.objects;
      this.objects = t.objects; // the newest record's: objects are the shared office's
    }
    // The authoritative pose of the first robot, for tests and anyone inspecting the page.
    if (id === this.robots.keys().next().value) {
      this.canvas.dataset.robotX = t.pose.x.toFixed(1);
      this.canvas.dataset.robotY = t.pose.y.toFixed(1);
    }
    this.invalidate();
  }

  /** The route of `robotId`'s active delivery (no id: the one robot's). */
  setRoute(points, robotId = "") {
    if (points.length === 0) this.routes.delete(robotId);
    else this.routes.set(robotId, points);
    this.invalidate();
  }

  /** Every robot as shown: [{id, colour, x, y}] (mm), in the order first seen. */
  robotsShown() {
    return [...this.robots.values()].map((r) => ({ id: r.id, colour: r.colour, x: r.target.x, y: r.target.y }));
  }

  /** RGB drawn inside `id`'s marker, behind its heading line (tests check the colour). */
  sampleRobot(id) {
    const r = this.robots.get(id);
    if (!r) return null;
    const dpr = this.canvas.width / this.canvas.clientWidth;
    const back = 0.5 * Math.max(7, 35 * this.scale);
    const [cx, cy] = this.toCanvas(r.shown.x, r.shown.y);
    const x = cx - Math.cos(r.shown.heading) * back;
    const y = cy + Math.sin(r.shown.heading) * back;
    const px = this.ctx.getImageData(Math.round(x * dpr), Math.round(y * dpr), 1, 1).data;
    return [px[0], px[1], px[2]];
  }

  setDoorsClickable(on) {
    this.doorsClickable = on;
    this.canvas.setAttribute(
      "aria-label",
      on
        ? "Map of the office with the robot; click a door to open or close it, a room to pick it for a delivery"
        : "Map of the office with the robot; click a room to pick it for a delivery",
    );
  }

  /** Map mm (y up) to canvas CSS pixels. */
  toCanvas(x, y) {
    const [, height] = this.world.size;
    return [PAD + x * this.scale, PAD + (height - y) * this.scale];
  }

  /** RGB at `n` points along a door, as drawn (for tests checking the rendered colour). */
  sampleDoor(room, n = 5) {
    const door = this.doors.get(room);
    if (!door) return [];
    const dpr = this.canvas.width / this.canvas.clientWidth;
    const out = [];
    for (let i = 1; i <= n; i += 1) {
      const f = i / (n + 1);
      const [cx, cy] = this.toCanvas(door.a[0] + (door.b[0] - door.a[0]) * f, door.a[1] + (door.b[1] - door.a[1]) * f);
      const px = this.ctx.getImageData(Math.round(cx * dpr), Math.round(cy * dpr), 1, 1).data;
      out.push([px[0], px[1], px[2]]);
    }
    return out;
  }

  invalidate() {
    if (this.frameRequested || !this.world) return;
    this.frameRequested = true;
    requestAnimationFrame((now) => this.#frame(now));
  }

  #resize() {
    if (!this.world) return;
    const [w, h] = this.world.size;
    const cssWidth = this.canvas.parentElement.clientWidth;
    if (cssWidth <= 0) return;
    this.scale = (cssWidth - 2 * PAD) / w;
    const cssHeight = Math.round(h * this.scale + 2 * PAD);
    const dpr = window.devicePixelRatio || 1;
    for (const c of [this.canvas, this.staticLayer]) {
      c.width = Math.round(cssWidth * dpr);
      c.height = Math.round(cssHeight * dpr);
    }
    this.canvas.style.height = `${cssHeight}px`;
    this.dpr = dpr;
    this.#drawStatic();
    this.invalidate();
  }

  #drawStatic() {
    const ctx = this.staticLayer.getContext("2d");
    const world = this.world;
    ctx.setTransform(this.dpr, 0, 0, this.dpr, 0, 0);
    ctx.clearRect(0, 0, this.staticLayer.width, this.staticLayer.height);

    for (const region of world.regions) {
      const [x0, y0, x1, y1] = region.rect;
      const [ax, ay] = this.toCanvas(x0, y1);
      const [bx, by] = this.toCanvas(x1, y0);
      ctx.fillStyle = region.kind === "corridor" ? INK.corridor : INK.room;
      ctx.fillRect(ax, ay, bx - ax, by - ay);
    }

    for (const light of world.lights) {
      const [cx, cy] = this.toCanvas(...light.at);
      const radius = 150 * this.scale * Math.max(0.5, light.intensity);
      const glow = ctx.createRadialGradient(cx, cy, 0, cx, cy, radius);
      glow.addColorStop(0, "rgba(255, 214, 10, 0.55)");
      glow.addColorStop(1, "rgba(255, 214, 10, 0)");
      ctx.fillStyle = glow;
      ctx.beginPath();
      ctx.arc(cx, cy, radius, 0, 2 * Math.PI);
      ctx.fill();
    }

    const fontPx = Math.max(11, Math.min(15, 40 * this.scale));
    ctx.font = `600 ${fontPx}px system-ui, sans-serif`;
    ctx.textBaseline = "top";
    for (const region of world.regions) {
      const [x0, y0, , y1] = region.rect;
      const door = this.doors.get(region.name);
      // Room labels sit at the far side from the corridor, out of the robot's way.
      const top = region.kind === "corridor" || y0 >= world.size[1] / 2;
      const [lx, ly] = this.toCanvas(x0, top ? y1 : y0);
      const x = lx + 8;
      const y = top ? ly + 6 : ly - fontPx - 6;
      if (door) {
        ctx.fillStyle = cssColour(door.colour);
        ctx.fillRect(x, y + 2, fontPx * 0.7, fontPx * 0.7);
      }
      ctx.fillStyle = INK.label;
      const named = region.display_name && region.display_name.toLowerCase() !== region.name.toLowerCase();
      ctx.fillText(named ? `${region.name} · ${region.display_name}` : region.name, x + (door ? fontPx : 0), y);
    }

    ctx.strokeStyle = INK.wall;
    ctx.lineWidth = Math.max(2, 12 * this.scale);
    ctx.lineCap = "square";
    ctx.beginPath();
    for (const wall of world.walls) {
      ctx.moveTo(...this.toCanvas(...wall.a));
      ctx.lineTo(...this.toCanvas(...wall.b));
    }
    ctx.stroke();
  }

  #frame(now) {
    this.frameRequested = false;
    const ctx = this.ctx;
    ctx.setTransform(1, 0, 0, 1, 0, 0);
    ctx.clearRect(0, 0, this.canvas.width, this.canvas.height);
    ctx.drawImage(this.staticLayer, 0, 0);
    ctx.setTransform(this.dpr, 0, 0, this.dpr, 0, 0);

    let moving = false;
    for (const r of this.robots.values()) moving = this.#tween(r, now) || moving;

    this.#drawDoors();
    this.#drawObjects();
    for (const [id, points] of this.routes) this.#drawRoute(points, this.robots.get(id) ?? this.robots.values().next().value);
    for (const r of this.robots.values()) this.#drawTrail(r);
    for (const r of this.robots.values()) this.#drawRobot(r);

    if (moving) this.invalidate();
  }

  #tween(r, now) {
    const f = Math.min(1, (now - r.t0) / TWEEN_MS);
    r.shown.x = r.from.x + (r.target.x - r.from.x) * f;
    r.shown.y = r.from.y + (r.target.y - r.from.y) * f;
    let dh = r.target.heading - r.from.heading;
    dh = Math.atan2(Math.sin(dh), Math.cos(dh)); // the short way round
    r.shown.heading = r.from.heading + dh * f;
    return f < 1;
  }

  #drawDoors() {
    const ctx = this.ctx;
    ctx.lineCap = "butt";
    ctx.lineWidth = Math.max(5, 26 * this.scale);
    for (const [room, door] of this.doors) {
      ctx.strokeStyle = door.open ? cssColour(door.colour) : "#000000";
      ctx.beginPath();
      ctx.moveTo(...this.toCanvas(...door.a));
      ctx.lineTo(...this.toCanvas(...door.b));
      ctx.stroke();
      // What the map shows, readable from the page.
      this.canvas.dataset[`door${room[0].toUpperCase()}${room.slice(1)}`] = door.open ? "open" : "closed";
    }
  }

  #drawObjects() {
    const ctx = this.ctx;
    // Live object positions come with telemetry; until then, the spots from the world.
    const objects = this.objects ?? this.world.objects.map((o) => ({ x: o.at[0], y: o.at[1], held: false }));
    const size = Math.max(6, 24 * this.scale);
    for (const o of objects) {
      const [cx, cy] = this.toCanvas(o.x, o.y);
      ctx.fillStyle = o.held ? (this.#holder(o)?.colour ?? INK.held) : INK.object;
      ctx.strokeStyle = "#ffffff";
      ctx.lineWidth = 1.5;
      ctx.fillRect(cx - size / 2, cy - size / 2, size, size);
      ctx.strokeRect(cx - size / 2, cy - size / 2, size, size);
    }
  }

  /** The robot nearest a held object (the one carrying it). */
  #holder(o) {
    let best = null;
    for (const r of this.robots.values()) {
      const d = Math.hypot(r.target.x - o.x, r.target.y - o.y);
      if (!best || d < best.d) best = { d, r };
    }
    return best?.r ?? null;
  }

  #drawRoute(route, robot) {
    if (route.length === 0) return;
    const ctx = this.ctx;
    const ink = robot && this.robots.size > 1 ? robot.colour : INK.route;
    const pending = route.filter((p) => p.state !== "done");
    ctx.save();
    ctx.strokeStyle = ink;
    ctx.lineWidth = 2;
    ctx.setLineDash([7, 6]);
    ctx.beginPath();
    if (robot) ctx.moveTo(...this.toCanvas(robot.shown.x, robot.shown.y));
    for (const [i, p] of pending.entries()) {
      const [x, y] = this.toCanvas(p.x, p.y);
      if (i === 0 && !robot) ctx.moveTo(x, y);
      else ctx.lineTo(x, y);
    }
    ctx.stroke();
    ctx.setLineDash([]);
    ctx.font = "600 11px system-ui, sans-serif";
    ctx.textBaseline = "middle";
    for (const [i, p] of route.entries()) {
      if (p.via) continue; // a door passed on the way, not a module's place
      // Points are numbered like the module list in the robot panel.
      const [x, y] = this.toCanvas(p.x, p.y);
      ctx.fillStyle = p.state === "done" ? "#a0aec0" : p.state === "current" ? ink : "#ffffff";
      ctx.strokeStyle = p.state === "done" ? "#a0aec0" : ink;
      ctx.lineWidth = 2;
      ctx.beginPath();
      ctx.arc(x, y, 9, 0, 2 * Math.PI);
      ctx.fill();
      ctx.stroke();
      ctx.fillStyle = p.state === "current" ? "#ffffff" : p.state === "done" ? "#ffffff" : ink;
      ctx.textAlign = "center";
      ctx.fillText(String(p.n ?? i + 1), x, y + 0.5);
    }
    ctx.restore();
  }

  #drawTrail(r) {
    const ctx = this.ctx;
    const n = r.trail.length;
    if (n < 2) return;
    ctx.lineCap = "round";
    ctx.lineJoin = "round";
    ctx.lineWidth = Math.max(2, 10 * this.scale);
    // Older segments fade out: strokes of a few points each, alpha rising with age order.
    const chunk = 8;
    for (let start = 0; start < n - 1; start += chunk) {
      const end = Math.min(n - 1, start + chunk);
      ctx.strokeStyle = withAlpha(r.colour, 0.05 + 0.55 * (end / n) ** 2);
      ctx.beginPath();
      ctx.moveTo(...this.toCanvas(r.trail[start].x, r.trail[start].y));
      for (let i = start + 1; i <= end; i += 1) ctx.lineTo(...this.toCanvas(r.trail[i].x, r.trail[i].y));
      ctx.stroke();
    }
  }

  #drawRobot(r) {
    const ctx = this.ctx;
    const [cx, cy] = this.toCanvas(r.shown.x, r.shown.y);
    const radius = Math.max(7, 35 * this.scale); // Khepera II: 70 mm across
    ctx.fillStyle = r.colour;
    ctx.strokeStyle = "#1a202c";
    ctx.lineWidth = 2;
    ctx.beginPath();
    ctx.arc(cx, cy, radius, 0, 2 * Math.PI);
    ctx.fill();
    ctx.stroke();
    // Its id, above the marker, in its colour on a white halo.
    ctx.font = "700 12px system-ui, sans-serif";
    ctx.textAlign = "center";
    ctx.textBaseline = "bottom";
    ctx.lineWidth = 3;
    ctx.strokeStyle = "#ffffff";
    ctx.strokeText(r.id, cx, cy - radius - 3);
    ctx.fillStyle = r.colour;
    ctx.fillText(r.id, cx, cy - radius - 3);
    // Heading: counter-clockwise from +x in the world; the canvas y axis points down.
    const hx = Math.cos(r.shown.heading);
    const hy = -Math.sin(r.shown.heading);
    ctx.strokeStyle = "#ffffff";
    ctx.lineWidth = 2.5;
    ctx.beginPath();
    ctx.moveTo(cx, cy);
    ctx.lineTo(cx + hx * radius * 0.95, cy + hy * radius * 0.95);
    ctx.stroke();
  }

  /** The event's position in world mm. */
  #worldPoint(event) {
    const rect = this.canvas.getBoundingClientRect();
    const [, height] = this.world.size;
    return [(event.clientX - rect.left - PAD) / this.scale, height - (event.clientY - rect.top - PAD) / this.scale];
  }

  /** The room (not the corridor) under the event, or null. */
  #roomAt(event) {
    if (!this.world) return null;
    const [x, y] = this.#worldPoint(event);
    const hit = this.world.regions.find((r) => r.kind === "room" && r.rect[0] <= x && x <= r.rect[2] && r.rect[1] <= y && y <= r.rect[3]);
    return hit ? hit.name : null;
  }

  #doorAt(event) {
    if (!this.world) return null;
    const [x, y] = this.#worldPoint(event);
    for (const [room, door] of this.doors) {
      if (distanceToSegment([x, y], door.a, door.b) <= DOOR_HIT_MM) return room;
    }
    return null;
  }

  #click(event) {
    const door = this.doorsClickable ? this.#doorAt(event) : null;
    if (door) {
      this.onDoorClick(door);
      return;
    }
    const room = this.#roomAt(event);
    if (room) this.onRoomClick(room);
  }
}

function distanceToSegment([px, py], [ax, ay], [bx, by]) {
  const dx = bx - ax;
  const dy = by - ay;
  const len2 = dx * dx + dy * dy;
  const t = len2 === 0 ? 0 : Math.max(0, Math.min(1, ((px - ax) * dx + (py - ay) * dy) / len2));
  return Math.hypot(px - (ax + t * dx), py - (ay + t * dy));
}

/**
 * Waypoints of a module sequence on the map: where each module takes the robot.
 * `sequence` is [{modules: [{module, params, state}]}] with rooms already resolved;
 * `modules` maps a module's name to its catalogue entry (GET /api/modules): where it
 * leaves the robot (`ends`) and what it does to the gripper (`grip_delta`).
 */
export function routeOf(sequence, world, fromRoom, modules) {
  const regions = new Map(world.regions.map((r) => [r.name, r]));
  const doors = new Map(world.doors.map((d) => [d.room, d]));
  const centre = (room) => {
    const r = regions.get(room);
    return r ? [(r.rect[0] + r.rect[2]) / 2, (r.rect[1] + r.rect[3]) / 2] : null;
  };
  const points = [];
  let room = fromRoom;
  let n = 0; // module number, as in the robot panel's list
  for (const subtask of sequence) {
    for (const m of subtask.modules) {
      n += 1;
      let at = null;
      const spec = modules.get(m.module);
      if (spec?.ends === "room_param" && m.params?.room) {
        // Leave the current room through its own door: the route follows the walls.
        const exit = room !== m.params.room && doors.get(room);
        if (exit) points.push({ x: (exit.a[0] + exit.b[0]) / 2, y: (exit.a[1] + exit.b[1]) / 2, via: true, state: m.state ?? "pending" });
        room = m.params.room;
        const door = doors.get(room);
        at = door ? [(door.a[0] + door.b[0]) / 2, (door.a[1] + door.b[1]) / 2] : centre(room);
      } else if (spec?.grip_delta > 0) {
        const spot = world.objects.find((o) => o.room === room);
        at = spot ? spot.at : centre(room);
      } else if (spec?.grip_delta < 0) {
        at = centre(room);
      }
      // The others (leaving a room for the corridor, the reflexes) have no place of their own.
      if (at) points.push({ x: at[0], y: at[1], n, label: m.module, state: m.state ?? "pending" });
    }
  }
  return points;
}
