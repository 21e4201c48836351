// The REST API client: bearer token, JSON bodies and the uniform 4xx shape.

const TOKEN_KEY = "errand.token";

/** An API answer that was not 2xx; `detail` is the body's `[{loc, msg, type}]`. */
export class ApiError extends Error {
  constructor(status, detail) {
    super(detail.map((d) => d.msg).join("; ") || `HTTP ${status}`);
    this.status = status;
    this.detail = detail;
  }
}

// Per tab: a signed-in tab does not sign in the other tabs of the browser.
export const token = {
  get: () => sessionStorage.getItem(TOKEN_KEY),
  set: (value) => sessionStorage.setItem(TOKEN_KEY, value),
  clear: () => sessionStorage.removeItem(TOKEN_KEY),
};

let onUnauthorised = () => {};

/** Called when the server says the token is no longer good (expired or revoked). */
export function whenUnauthorised(callback) {
  onUnauthorised = callback;
}

async function request(method, path, { json, form, text = false } = {}) {
  const headers = { Accept: text ? "text/csv" : "application/json" };
  const current = token.get();
  if (current) headers.Authorization = `Bearer ${current}`;
  let body;
  if (json !== undefined) {
    headers["Content-Type"] = "application/json";
    body = JSON.stringify(json);
  } else if (form !== undefined) {
    body = new URLSearchParams(form);
  }
  let response;
  try {
    response = await fetch(path, { method, headers, body });
  } catch {
    throw new ApiError(0, [{ loc: [], msg: "the service cannot be reached", type: "network" }]);
  }
  if (response.status === 204) return null;
  if (text && response.ok) return response.text();
  const data = await response.json().catch(() => null);
  if (!response.ok) {
    const detail = Array.isArray(data?.detail)
      ? data.detail
      : [{ loc: [], msg: `HTTP ${response.status}`, type: "error" }];
    // A failed sign-in is a 401 too, but that one belongs to the form.
    if (response.status === 401 && path !== "/api/auth/token") onUnauthorised();
    throw new ApiError(response.status, detail);
  }
  return data;
}

export const api = {
  signIn: (username, password) => request("POST", "/api/auth/token", { form: { username, password } }),
  signOut: () => request("POST", "/api/auth/logout"),
  me: () => request("GET", "/api/me"),
  eventsTicket: () => request("POST", "/api/events/ticket"),
  rooms: () => request("GET", "/api/rooms"),
  world: () => request("GET", "/api/world"),
  queue: () => request("GET", "/api/queue"),
  robots: () => request("GET", "/api/robots"),
  library: () => request("GET", "/api/library"),
  modules: () => request("GET", "/api/modules"),
  /** The modules a `command` task from `fromRoom` to `toRoom` runs, rooms filled in by the server. */
  librarySequence: (command, fromRoom, toRoom) => {
    const rooms = new URLSearchParams({ to_room: toRoom });
    if (fromRoom) rooms.set("from_room", fromRoom);
    return request("GET", `/api/library/${encodeURIComponent(command)}/sequence?${rooms}`);
  },
  myDeliveries: () => request("GET", "/api/deliveries?mine=true&limit=50"),
  delivery: (id) => request("GET", `/api/deliveries/${id}`),
  /** The history: `filters` are GET /api/deliveries' query parameters. */
  history: (filters) => request("GET", `/api/deliveries?${new URLSearchParams(filters)}`),
  historyCsv: (filters) => request("GET", `/api/deliveries.csv?${new URLSearchParams(filters)}`, { text: true }),
  submit: (body) => request("POST", "/api/deliveries", { json: body }),
  feedback: (id, kind) => request("POST", `/api/deliveries/${id}/feedback`, { json: { kind } }),
  cancel: (id) => request("POST", `/api/deliveries/${id}/cancel`),
  supplySequence: (id, definition) =>
    request("POST", `/api/deliveries/${id}/sequence`, { json: { definition } }),
  setDoor: (room, open) => request("POST", `/api/world/doors/${encodeURIComponent(room)}`, { json: { open } }),
  speed: () => request("GET", "/api/world/speed"),
  setSpeed: (speed) => request("PUT", "/api/world/speed", { json: { speed } }),
  addUser: (body) => request("POST", "/api/users", { json: body }),
  users: () => request("GET", "/api/users"),
  stats: (window) => request("GET", `/api/stats?${new URLSearchParams(window)}`),
  updateUser: (name, change) => request("PATCH", `/api/users/${encodeURIComponent(name)}`, { json: change }),
  changePassword: (current, next) => request("PUT", "/api/me/password", { json: { current, new: next } }),
  putLibrary: (command, definition, reason) =>
    request("PUT", `/api/library/${encodeURIComponent(command)}`, { json: { definition, reason } }),
};
