// The track as GET /api/v1/tracks/{name} gives it, with its two edges and the half-widths at an
// arc length (the dashboard's own off-track check for races driven from outside).

export class TrackGeometry {
  constructor(t) {
    this.name = t.name;
    this.closed = t.closed;
    this.length = t.length;
    this.bbox = t.bbox;
    this.start = t.start;
    this.finish = t.finish;
    this.startS = t.start_s;
    this.finishS = t.finish_s;
    this.s = t.s;
    this.center = t.centerline;
    this.wLeft = t.w_left;
    this.wRight = t.w_right;
    this.left = [];
    this.right = [];
    const n = this.center.length;
    for (let i = 0; i < n; i++) {
      const prev = this.center[i > 0 ? i - 1 : (this.closed ? n - 1 : 0)];
      const next = this.center[i < n - 1 ? i + 1 : (this.closed ? 0 : n - 1)];
      let tx = next[0] - prev[0], ty = next[1] - prev[1];
      const norm = Math.hypot(tx, ty) || 1;
      tx /= norm; ty /= norm;
      const [x, y] = this.center[i];
      // Left of the direction of travel is +90 degrees from the tangent.
      this.left.push([x - ty * this.wLeft[i], y + tx * this.wLeft[i]]);
      this.right.push([x + ty * this.wRight[i], y - tx * this.wRight[i]]);
    }
  }

  // Half-widths [left, right] at unwrapped arc length s (linear between samples).
  widthsAt(s) {
    const s0 = this.s[0], n = this.s.length;
    let q = s;
    if (this.closed) q = s0 + ((((s - s0) % this.length) + this.length) % this.length);
    if (q <= this.s[0]) return [this.wLeft[0], this.wRight[0]];
    if (q >= this.s[n - 1]) return [this.wLeft[n - 1], this.wRight[n - 1]];
    let lo = 0, hi = n - 1;
    while (hi - lo > 1) {
      const mid = (lo + hi) >> 1;
      if (this.s[mid] <= q) lo = mid; else hi = mid;
    }
    const f = (q - this.s[lo]) / (this.s[hi] - this.s[lo] || 1);
    return [this.wLeft[lo] + f * (this.wLeft[hi] - this.wLeft[lo]),
            this.wRight[lo] + f * (this.wRight[hi] - this.wRight[lo])];
  }
}
