// The live feed: one EventSource on /api/events.
//
// EventSource cannot send an Authorization header, and a token in a URL ends up in logs,
// so each connection first asks for a single-use ticket (POST /api/events/ticket, with
// the token in the header) and puts that in the URL. A used ticket cannot reconnect,
// so after a dropped connection we start a new EventSource ourselves, with a new ticket
// and `after=` the last event id we saw: the server replays the queue events we missed.
// If the token is gone (signed out, expired, the user disabled), the ticket request
// answers 401 and the page signs out. Nothing here polls.

import { api } from "./api.js";

const RETRY_MS = [1000, 2000, 5000, 10000];

export class LiveFeed {
  /**
   * @param {() => string|null} getToken
   * @param {{[type: string]: (data: object, id: string) => void}} handlers  queue, robot, world, notice
   * @param {{onState: (s: "connecting"|"live"|"reconnecting"|"offline") => void, onOpen: () => void, onRejected: () => Promise<boolean>}} hooks
   *   `onRejected` is asked whether to keep trying after the server refused the stream.
   */
  constructor(getToken, handlers, hooks) {
    this.getToken = getToken;
    this.handlers = handlers;
    this.hooks = hooks;
    this.source = null;
    this.failures = 0;
    this.timer = null;
    this.lastId = null; // for a fresh EventSource after a give-up
  }

  async start() {
    this.stop();
    const t = this.getToken();
    if (!t) return;
    const attempt = (this.attempt = (this.attempt ?? 0) + 1);
    this.hooks.onState(this.failures ? "reconnecting" : "connecting");
    let ticket;
    try {
      ticket = (await api.eventsTicket()).ticket;
    } catch (error) {
      if (attempt !== this.attempt) return; // stopped or restarted meanwhile
      this.hooks.onState("offline");
      if (error?.status === 401) return; // the token is gone: api.js signs us out
      this.retryLater();
      return;
    }
    if (attempt !== this.attempt) return;
    const params = new URLSearchParams({ ticket });
    // First connection: replay recent history for the log and the "why" panels.
    params.set("after", this.lastId ?? "0");
    const source = new EventSource(`/api/events?${params}`);
    this.source = source;
    source.onopen = () => {
      this.failures = 0;
      this.hooks.onState("live");
      this.hooks.onOpen();
    };
    source.onerror = async () => {
      // The ticket is used up, so the browser's own reconnect cannot work: close this
      // source and open a new one with a new ticket (unless the token is gone).
      source.close();
      if (this.source !== source) return;
      this.source = null;
      this.hooks.onState("offline");
      if (!(await this.hooks.onRejected())) return;
      this.retryLater();
    };
    for (const [type, handle] of Object.entries(this.handlers)) {
      source.addEventListener(type, (event) => {
        if (event.lastEventId) this.lastId = event.lastEventId;
        let data;
        try {
          data = JSON.parse(event.data);
        } catch {
          return; // not ours to show
        }
        handle(data, event.lastEventId);
      });
    }
  }

  retryLater() {
    const wait = RETRY_MS[Math.min(this.failures, RETRY_MS.length - 1)];
    this.failures += 1;
    clearTimeout(this.timer);
    this.timer = setTimeout(() => this.start(), wait);
  }

  stop() {
    this.attempt = (this.attempt ?? 0) + 1; // a ticket request under way is dropped
    clearTimeout(this.timer);
    this.source?.close();
    this.source = null;
  }
}
