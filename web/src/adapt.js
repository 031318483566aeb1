// Frame rate and frame size adaptation with hysteresis.
//
// Input: the round-trip latency of each result (capture to result arrival, ms). When its
// median over the last second stays above `highMs` for `downAfterMs`, the controller
// steps one rung down; when it stays below `lowMs` for `upAfterMs`, one rung up. After a
// change it waits `holdMs` and forgets older samples, so one change settles before the
// next. Stepping down lowers the frame size first, then the frame rate; stepping up
// raises the frame rate first, then the size. (With one frame in flight, a latency above
// `highMs` already holds the frame rate below 1000 / highMs: a lower rate target relieves
// nothing until the frames are as small as they go.)
//
// A step down that does not cut the latency by `minGain` (a slow network, not a loaded
// server or phone: smaller frames do not help) is undone, and the controller does not
// step below that rung for `retryAfterMs`.

export const FPS_LEVELS = [30, 24, 20, 15, 10];
export const SIZE_LEVELS = [480, 400, 320, 240];

// Levels at and below `cap`, with `cap` itself first when it is not a standard level.
export function levelsBelow(levels, cap) {
  const below = levels.filter((x) => x <= cap);
  return below[0] === cap ? below : [cap, ...below];
}

export class Adapter {
  constructor({ fpsCap = 30, sizeCap = 480, highMs = 150, lowMs = 80, downAfterMs = 1000, upAfterMs = 4000, holdMs = 2000, minGain = 0.1, retryAfterMs = 60000, enabled = true } = {}) {
    this.fpsLevels = levelsBelow(FPS_LEVELS, fpsCap);
    this.sizeLevels = levelsBelow(SIZE_LEVELS, sizeCap);
    Object.assign(this, { highMs, lowMs, downAfterMs, upAfterMs, holdMs, minGain, retryAfterMs, enabled });
    this.fpsIdx = 0;
    this.sizeIdx = 0;
    this.samples = [];  // [time, ms]
    this.highSince = null;
    this.lowSince = null;
    this.lastChange = -Infinity;
    this.trial = null;  // {medianBefore} after a step down, until it is judged
    this.floor = null;  // {rung, until}: no step below this rung before then
  }
  get fps() {
    return this.fpsLevels[this.fpsIdx];
  }
  get longSide() {
    return this.sizeLevels[this.sizeIdx];
  }
  get rung() {
    return this.fpsIdx + this.sizeIdx;
  }
  reset(now) {
    this.samples.length = 0;
    this.highSince = this.lowSince = null;
    this.lastChange = now;
  }
  // Adds one sample; returns 'fps' or 'size' when that level changed, else null.
  add(now, latencyMs) {
    if (!this.enabled) return null;
    this.samples.push([now, latencyMs]);
    while (this.samples.length && now - this.samples[0][0] > 1000) this.samples.shift();
    if (now - this.lastChange < this.holdMs || this.samples.length < 4) return null;
    const sorted = this.samples.map((s) => s[1]).sort((a, b) => a - b);
    const median = sorted[sorted.length >> 1];
    let changed = null;
    if (this.trial) {
      const gained = median <= this.trial.medianBefore * (1 - this.minGain);
      if (!gained) {
        changed = this.stepUp();
        this.floor = { rung: this.rung, until: now + this.retryAfterMs };
      }
      this.trial = null;
      if (changed) {
        this.reset(now);
        return changed;
      }
    }
    this.highSince = median > this.highMs ? (this.highSince ?? now) : null;
    this.lowSince = median < this.lowMs ? (this.lowSince ?? now) : null;
    const floored = this.floor && now < this.floor.until && this.rung >= this.floor.rung;
    if (this.highSince !== null && now - this.highSince >= this.downAfterMs && !floored) {
      changed = this.stepDown();
      if (changed) this.trial = { medianBefore: median };
    } else if (this.lowSince !== null && now - this.lowSince >= this.upAfterMs) {
      changed = this.stepUp();
    }
    if (changed) this.reset(now);
    return changed;
  }
  stepDown() {
    if (this.sizeIdx < this.sizeLevels.length - 1) {
      this.sizeIdx++;
      return 'size';
    }
    if (this.fpsIdx < this.fpsLevels.length - 1) {
      this.fpsIdx++;
      return 'fps';
    }
    return null;
  }
  stepUp() {
    if (this.fpsIdx > 0) {
      this.fpsIdx--;
      return 'fps';
    }
    if (this.sizeIdx > 0) {
      this.sizeIdx--;
      return 'size';
    }
    return null;
  }
}
