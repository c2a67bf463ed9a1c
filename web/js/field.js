// The (r, z) field of both chambers at one instant: cells coloured by pressure,
// temperature or speed on one colour scale (fixed over the run so change shows), the
// cylinder drawn in section (mirrored about the axis), the piston and rod in place.

import { fmt, h, num } from './dom.js';

export const QUANTITIES = {
  p: { label: 'Pressure', unit: 'bar', scale: 1e-5, of: (c, i) => c.p[i] },
  T: { label: 'Temperature', unit: 'K', scale: 1, of: (c, i) => c.T[i] },
  speed: { label: 'Speed', unit: 'm/s', scale: 1, of: (c, i) => Math.hypot(c.u_r[i], c.u_z[i]) },
};

// Viridis, sampled at nine stops.
const STOPS = ['#440154', '#472d7b', '#3b528b', '#2c728e', '#21918c', '#28ae80', '#5ec962', '#addc30', '#fde725']
  .map((hex) => [1, 3, 5].map((i) => parseInt(hex.slice(i, i + 2), 16)));

export function colour(t) {
  const x = Math.max(0, Math.min(1, t)) * (STOPS.length - 1);
  const i = Math.min(STOPS.length - 2, Math.floor(x));
  const f = x - i;
  const [a, b] = [STOPS[i], STOPS[i + 1]];
  return `rgb(${a.map((v, k) => Math.round(v + f * (b[k] - v))).join(',')})`;
}

/** The value range of a quantity over every frame and both chambers. */
function range(frames, key) {
  const q = QUANTITIES[key];
  let lo = Infinity;
  let hi = -Infinity;
  for (const frame of frames.frames) {
    for (const chamber of [frame.drive, frame.cushion]) {
      for (let i = 0; i < chamber.p.length; i += 1) {
        const v = q.of(chamber, i);
        if (v < lo) lo = v;
        if (v > hi) hi = v;
      }
    }
  }
  if (!(hi > lo)) hi = lo + 1e-9 + Math.abs(lo) * 1e-6;
  return [lo, hi];
}

/** Builds the field panel; returns {element, show(frameIndex), setQuantity(key)}. */
export function fieldView(frames) {
  const canvas = h('canvas', { class: 'field-canvas', id: 'field-canvas', width: 1100, height: 300 });
  const legend = h('canvas', { class: 'field-legend', width: 1100, height: 46 });
  const caption = h('div', { class: 'field-caption', id: 'field-caption' });
  let quantity = 'p';
  let ranges = {};
  let current = 0;

  const zMin = Math.min(...frames.frames.map((f) => f.drive.z_faces[0]));
  const zMax = Math.max(...frames.frames.map((f) => f.cushion.z_faces[f.cushion.z_faces.length - 1]));
  const margin = { left: 40, right: 40, top: 20, bottom: 34 };

  function toPixel(z, r) {
    const w = canvas.width - margin.left - margin.right;
    const hgt = canvas.height - margin.top - margin.bottom;
    const R = frames.bore_radius;
    return [margin.left + ((z - zMin) / (zMax - zMin)) * w, margin.top + ((R - r) / (2 * R)) * hgt];
  }

  function drawChamber(ctx, chamber, q, [lo, hi]) {
    const nr = chamber.r_faces.length - 1;
    const nz = chamber.z_faces.length - 1;
    for (let iz = 0; iz < nz; iz += 1) {
      for (let ir = 0; ir < nr; ir += 1) {
        ctx.fillStyle = colour((q.of(chamber, iz * nr + ir) - lo) / (hi - lo));
        const [x0, yTop] = toPixel(chamber.z_faces[iz], chamber.r_faces[ir + 1]);
        const [x1, yIn] = toPixel(chamber.z_faces[iz + 1], chamber.r_faces[ir]);
        const w = x1 - x0 + 0.6;
        // upper half, then its mirror image below the axis
        ctx.fillRect(x0, yTop, w, yIn - yTop + 0.6);
        const [, yInB] = toPixel(0, -chamber.r_faces[ir]);
        const [, yOutB] = toPixel(0, -chamber.r_faces[ir + 1]);
        ctx.fillRect(x0, yInB, w, yOutB - yInB + 0.6);
      }
    }
  }

  function drawHardware(ctx, frame) {
    const R = frames.bore_radius;
    const rod = frames.rod_radius;
    const thickness = 0.012 * (zMax - zMin);
    const x = frame.piston_position;
    ctx.fillStyle = '#9ca3af';
    ctx.strokeStyle = '#374151';
    ctx.lineWidth = 1.5;
    // rod: through the drive chamber when it is the rod side, else through the cushion
    if (rod > 0) {
      const [a, top] = frames.drive_side === 'rod' ? toPixel(zMin - 0.02 * (zMax - zMin), rod) : toPixel(x, rod);
      const [b, bottom] = frames.drive_side === 'rod' ? toPixel(x, -rod) : toPixel(zMax + 0.02 * (zMax - zMin), -rod);
      ctx.fillRect(a, top, b - a, bottom - top);
      ctx.strokeRect(a, top, b - a, bottom - top);
    }
    const [p0, pTop] = toPixel(x - thickness / 2, R);
    const [p1, pBottom] = toPixel(x + thickness / 2, -R);
    ctx.fillStyle = '#4b5563';
    ctx.fillRect(p0, pTop, p1 - p0, pBottom - pTop);
    // the barrel
    const [c0, top] = toPixel(zMin, R);
    const [c1, bottom] = toPixel(zMax, -R);
    ctx.strokeStyle = '#111827';
    ctx.lineWidth = 2;
    ctx.strokeRect(c0, top, c1 - c0, bottom - top);
    // axis
    const [, axisY] = toPixel(0, 0);
    ctx.setLineDash([8, 4, 2, 4]);
    ctx.lineWidth = 1;
    ctx.strokeStyle = 'rgba(255,255,255,0.6)';
    ctx.beginPath();
    ctx.moveTo(c0 - 10, axisY);
    ctx.lineTo(c1 + 10, axisY);
    ctx.stroke();
    ctx.setLineDash([]);
    ctx.fillStyle = '#374151';
    ctx.font = '13px system-ui, sans-serif';
    ctx.textBaseline = 'top';
    ctx.fillText('drive', c0 + 4, bottom + 6);
    ctx.textAlign = 'right';
    ctx.fillText('cushion', c1 - 4, bottom + 6);
    ctx.textAlign = 'center';
    ctx.textBaseline = 'bottom';
    ctx.fillText(`piston ${fmt(x, 'mm', 4)}`, Math.max(c0 + 60, Math.min(c1 - 60, (p0 + p1) / 2)), top - 3);
    ctx.textAlign = 'left';
  }

  function drawLegend(q, [lo, hi]) {
    const ctx = legend.getContext('2d');
    ctx.clearRect(0, 0, legend.width, legend.height);
    const x0 = margin.left;
    const w = legend.width - margin.left - margin.right;
    for (let i = 0; i < w; i += 1) {
      ctx.fillStyle = colour(i / (w - 1));
      ctx.fillRect(x0 + i, 4, 1.5, 14);
    }
    ctx.fillStyle = '#374151';
    ctx.font = '12px system-ui, sans-serif';
    ctx.textBaseline = 'top';
    for (let k = 0; k <= 4; k += 1) {
      const v = lo + (k / 4) * (hi - lo);
      ctx.textAlign = k === 0 ? 'left' : k === 4 ? 'right' : 'center';
      ctx.fillText(num(v * q.scale, 4), x0 + (k / 4) * w, 22);
    }
    ctx.textAlign = 'center';
    ctx.fillText(`${q.label} (${q.unit})`, x0 + w / 2, 34);
    ctx.textAlign = 'left';
  }

  function show(index) {
    current = Math.max(0, Math.min(frames.frames.length - 1, index));
    const frame = frames.frames[current];
    const q = QUANTITIES[quantity];
    ranges[quantity] ||= range(frames, quantity);
    const ctx = canvas.getContext('2d');
    ctx.clearRect(0, 0, canvas.width, canvas.height);
    drawChamber(ctx, frame.drive, q, ranges[quantity]);
    drawChamber(ctx, frame.cushion, q, ranges[quantity]);
    drawHardware(ctx, frame);
    drawLegend(q, ranges[quantity]);
    caption.textContent = `t = ${fmt(frame.t, 'ms', 4)} · frame ${current + 1} of ${frames.frames.length} · piston at ${fmt(frame.piston_position, 'mm', 4)}`;
    canvas.dataset.frame = String(current);
  }

  return {
    element: h('div', { class: 'field-view' }, canvas, legend, caption),
    show,
    get current() { return current; },
    setQuantity(key) {
      quantity = key;
      show(current);
    },
  };
}

/** Index of the frame nearest in time to `t` (s); frames are in time order. */
export function nearestFrame(frames, t) {
  const list = frames.frames;
  let lo = 0;
  let hi = list.length - 1;
  while (hi - lo > 1) {
    const mid = (lo + hi) >> 1;
    if (list[mid].t <= t) lo = mid;
    else hi = mid;
  }
  return Math.abs(list[hi].t - t) < Math.abs(list[lo].t - t) ? hi : lo;
}
