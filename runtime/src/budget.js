// SPDX-License-Identifier: GPL-3.0-or-later
// A frame-time budget for the stones: while frames take longer than the budget the traced gems
// step down a ladder of levels (fewer internal bounces, then no dispersion, down to the entry's
// reflection and refraction alone), and step up again when the level above is known to fit.
// Bounce limits are uniforms; dispersion in or out is one of two programs per stone (./gems.js),
// both compiled when the mirror opens with a budget; a frame that compiles a shader anyway (the
// first) does not count.

/** The ladder, best first: the bounce limit per stone (its own level of detail still applies
 * below it) and whether dispersive stones trace three wavelengths. */
export const LEVELS = [
  { bounces: Infinity, dispersion: true },
  { bounces: 4, dispersion: true },
  { bounces: 4, dispersion: false },
  { bounces: 2, dispersion: false },
  { bounces: 1, dispersion: false },
  { bounces: 0, dispersion: false },
];

/** Calm frames (within the budget) before a step up is tried. */
const CALM = 8;
/** A step up to a level last seen over the budget is tried again after this many calm frames. */
const RETRY = 120;

export function describeLevel(level) {
  const { bounces, dispersion } = LEVELS[level];
  const b = bounces === Infinity ? 'every bounce' : bounces === 0 ? 'no internal bounce' : `at most ${bounces} bounce${bounces > 1 ? 's' : ''}`;
  return `${b}, ${dispersion ? 'dispersion' : 'no dispersion'}`;
}

export class FrameBudget {
  /** `ms`: the budget of one frame (e.g. 1000 / the video's fps). */
  constructor(ms) {
    if (!(Number(ms) > 0)) throw new RangeError(`a frame budget in ms (> 0), not ${ms}`);
    this.ms = Number(ms);
    this.level = 0;
    this.last = [];   // the last frame's ms seen at each level
    this.calm = 0;
    this.frames = 0;
  }

  /** The frame just rendered at `this.level` took `ms` (`compiled`: it compiled a shader, as the
   * first does): the level of the next one. */
  update(ms, compiled = false) {
    // a frame that compiles shaders (the first, the first at a level with another program) is
    // not the level's cost
    if (this.frames++ === 0 || compiled) return this.level;
    this.last[this.level] = ms;
    if (ms > this.ms) {
      this.calm = 0;
      if (this.level < LEVELS.length - 1) this.level++;
      return this.level;
    }
    this.calm++;
    if (this.level > 0 && this.calm >= CALM) {
      const above = this.last[this.level - 1];
      if (above === undefined || above <= 0.9 * this.ms || this.calm >= RETRY) {
        this.level--;
        this.calm = 0;
      }
    }
    return this.level;
  }
}
