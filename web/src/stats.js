// Small live statistics for window.vton: percentiles over the last samples, and event
// rates over a sliding time window.

// Percentiles over the newest `capacity` samples; `n` counts every sample ever added.
export class Percentiles {
  constructor(capacity = 300) {
    this.buf = new Float64Array(capacity);
    this.len = 0;
    this.next = 0;
    this.n = 0;
  }
  add(x) {
    this.buf[this.next] = x;
    this.next = (this.next + 1) % this.buf.length;
    if (this.len < this.buf.length) this.len++;
    this.n++;
  }
  // Nearest-rank percentile (0..100) of the window, or null when empty.
  get(p) {
    if (!this.len) return null;
    const s = this.buf.slice(0, this.len).sort();
    return s[Math.min(this.len - 1, Math.floor((p / 100) * this.len))];
  }
  summary() {
    if (!this.len) return { p50: null, p99: null, n: this.n };
    const s = this.buf.slice(0, this.len).sort();
    const at = (p) => Math.round(s[Math.min(this.len - 1, Math.floor((p / 100) * this.len))] * 10) / 10;
    return { p50: at(50), p99: at(99), n: this.n };
  }
}

// Events (with an optional amount each) over the last `windowMs` milliseconds.
export class Rate {
  constructor(windowMs = 2000) {
    this.windowMs = windowMs;
    this.t = [];
    this.v = [];
  }
  add(now, amount = 1) {
    this.t.push(now);
    this.v.push(amount);
    this.trim(now);
  }
  trim(now) {
    let i = 0;
    while (i < this.t.length && now - this.t[i] > this.windowMs) i++;
    if (i) {
      this.t.splice(0, i);
      this.v.splice(0, i);
    }
  }
  count(now) {
    this.trim(now);
    return this.t.length;
  }
  sum(now) {
    this.trim(now);
    let s = 0;
    for (const x of this.v) s += x;
    return s;
  }
  perSecond(now) {
    return (this.count(now) * 1000) / this.windowMs;
  }
}
