// The live feed: one EventSource on /api/events.
//
// EventSource reconnects by itself after a dropped connection and sends Last-Event-ID,
// so the server replays the queue events we missed. It gives up only when the server
// answers with an error status (e.g. a revoked token); then we check the token and
// start a new EventSource after a growing pause. Nothing here polls.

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

  start() {
    this.stop();
    const t = this.getToken();
    if (!t) return;
    this.hooks.onState("connecting");
    const params = new URLSearchParams({ access_token: t });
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
      if (source.readyState === EventSource.CONNECTING) {
        this.hooks.onState("reconnecting"); // the browser retries by itself
        return;
      }
      // CLOSED: the browser gave up. Retry ourselves unless the token is gone.
      this.hooks.onState("offline");
      source.close();
      if (this.source !== source) return;
      if (!(await this.hooks.onRejected())) return;
      const wait = RETRY_MS[Math.min(this.failures, RETRY_MS.length - 1)];
      this.failures += 1;
      this.timer = setTimeout(() => this.start(), wait);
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

  stop() {
    clearTimeout(this.timer);
    this.source?.close();
    this.source = null;
  }
}
