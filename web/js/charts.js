// uPlot helpers: synchronised time charts with event markers, and scatter plots.
/* global uPlot */

export const COLOURS = ['#2563eb', '#dc2626', '#059669', '#d97706', '#7c3aed', '#0891b2'];

const EVENT_COLOURS = {
  unlock: '#64748b', release: '#059669', switch: '#d97706', valve: '#94a3b8',
  stop: '#7c3aed', reopen: '#0891b2', contact: '#dc2626',
};

/** Draw the run's events as labelled vertical lines (x in the chart's own time unit).
 *  `events` is the list, or a function giving the current one (charts that get new data). */
function eventMarkers(events) {
  return {
    hooks: {
      draw: [(u) => {
        const { ctx, bbox } = u;
        const list = typeof events === 'function' ? events() : events;
        ctx.save();
        ctx.font = `${10 * devicePixelRatio}px system-ui, sans-serif`;
        ctx.textBaseline = 'top';
        let row = 0;
        let lastX = -Infinity;
        for (const ev of list) {
          const x = Math.round(u.valToPos(ev.x, 'x', true));
          if (x < bbox.left || x > bbox.left + bbox.width) continue;
          ctx.strokeStyle = EVENT_COLOURS[ev.kind] || '#64748b';
          ctx.setLineDash(ev.kind === 'valve' ? [2, 3] : [5, 3]);
          ctx.lineWidth = devicePixelRatio;
          ctx.beginPath();
          ctx.moveTo(x, bbox.top);
          ctx.lineTo(x, bbox.top + bbox.height);
          ctx.stroke();
          if (ev.label) {
            // stagger labels of events close together so they stay readable
            row = x - lastX < 60 * devicePixelRatio ? (row + 1) % 5 : 0;
            lastX = x;
            ctx.fillStyle = ctx.strokeStyle;
            ctx.fillText(ev.label, x + 3 * devicePixelRatio, bbox.top + (2 + 12 * row) * devicePixelRatio);
          }
        }
        ctx.restore();
      }],
    },
  };
}

/** `#rrggbb` at an opacity, for the band fills. */
function translucent(hex, alpha) {
  const n = parseInt(hex.slice(1), 16);
  return `rgba(${(n >> 16) & 255}, ${(n >> 8) & 255}, ${n & 255}, ${alpha})`;
}

/**
 * Shade a band [lo, hi] behind each series that has one (the spread over the tolerance
 * scenarios). `getBands()` gives, per series (in order), `{lo, hi}` arrays on the chart's
 * x values, or null. Drawn after the canvas is cleared, so the lines stay on top.
 */
function bandFill(getBands, spec) {
  return {
    hooks: {
      drawClear: [(u) => {
        const bands = getBands();
        if (!bands) return;
        const { ctx, bbox } = u;
        const xs = u.data[0];
        ctx.save();
        ctx.beginPath();
        ctx.rect(bbox.left, bbox.top, bbox.width, bbox.height);
        ctx.clip();
        bands.forEach((band, i) => {
          const series = u.series[i + 1];
          if (!band || !series || !series.show) return;
          const y = (v) => u.valToPos(v, series.scale, true);
          ctx.fillStyle = translucent(spec.series[i].colour || COLOURS[i % COLOURS.length], 0.2);
          ctx.beginPath();
          for (let j = 0; j < xs.length; j += 1) {
            const x = u.valToPos(xs[j], 'x', true);
            if (j === 0) ctx.moveTo(x, y(band.hi[j]));
            else ctx.lineTo(x, y(band.hi[j]));
          }
          for (let j = xs.length - 1; j >= 0; j -= 1) ctx.lineTo(u.valToPos(xs[j], 'x', true), y(band.lo[j]));
          ctx.closePath();
          ctx.fill();
        });
        ctx.restore();
      }],
    },
  };
}

/** A y range that takes in the bands of the series on `scale` too. */
function rangeWithBands(getBands, spec, scale) {
  return (u, min, max) => {
    let lo = min;
    let hi = max;
    (getBands() || []).forEach((band, i) => {
      if (!band || (spec.series[i].scale || spec.axes[0].scale) !== scale) return;
      for (const v of band.lo) if (v < lo) lo = v;
      for (const v of band.hi) if (v > hi) hi = v;
    });
    return uPlot.rangeNum(lo, hi, 0.1, true);
  };
}

/**
 * The four charts of a launch, shared by the case page and the bench: per series the
 * series column it draws and the factor from SI to the axis unit.
 */
export const LAUNCH_CHARTS = [
  { title: 'Cart overload', axes: [{ scale: 'g', label: 'overload (g)' }], series: [{ label: 'cart overload (g)', column: 'a_cart_g' }] },
  {
    title: 'Piston speed and position',
    axes: [{ scale: 'speed', label: 'speed (m/s)' }, { scale: 'position', label: 'position (mm)' }],
    series: [{ label: 'speed (m/s)', column: 'v', scale: 'speed' }, { label: 'position (mm)', column: 'x', factor: 1e3, scale: 'position' }],
  },
  {
    title: 'Pressures (absolute)', axes: [{ scale: 'bar', label: 'pressure (bar)' }],
    series: [{ label: 'drive (bar)', column: 'p_drive', factor: 1e-5 }, { label: 'cushion (bar)', column: 'p_cushion', factor: 1e-5 }, { label: 'receiver (bar)', column: 'p_receiver', factor: 1e-5 }],
  },
  {
    title: 'Valve open fractions', height: 160, axes: [{ scale: 'f', label: 'open (–)' }],
    series: [{ label: 'supply', column: 'f_supply' }, { label: 'RV1', column: 'f_rv1' }, { label: 'RV2', column: 'f_rv2' }],
  },
];

/** A series column in a chart's unit. */
export function chartColumn(series, s) {
  const col = series[s.column] || [];
  return s.factor ? Array.from(col, (v) => v * s.factor) : col;
}

/** The launch charts' specs with the values of one run's series. */
export function launchChartSpecs(series) {
  return LAUNCH_CHARTS.map((spec) => ({ ...spec, series: spec.series.map((s) => ({ ...s, values: chartColumn(series, s) })) }));
}

/** The x and y data of a launch chart for `uPlot.setData`: time in ms, then each series. */
export function launchChartData(spec, series) {
  return [Array.from(series.t, (t) => t * 1e3), ...spec.series.map((s) => chartColumn(series, s))];
}

/**
 * One time chart. `spec` = {title, series: [{label, values, scale?, colour?}], axes:
 * [{scale, label}]}. Charts with the same `syncKey` share the cursor. `events` is a list
 * or a function giving the current one; `bands`, when given, is a function giving per
 * series `{lo, hi}` or null, drawn as shaded bands (see `bandFill`).
 */
export function timeChart(container, time, spec, { events = [], syncKey, width, onCursor, onZoom, bands }) {
  const scales = { x: { time: false } };
  for (const axis of spec.axes) scales[axis.scale] = bands ? { auto: true, range: rangeWithBands(bands, spec, axis.scale) } : { auto: true };
  const opts = {
    title: spec.title,
    width,
    height: spec.height || 190,
    scales,
    legend: { live: true },
    cursor: { sync: { key: syncKey, setSeries: false }, drag: { x: true, y: false } },
    series: [
      { label: 'time (ms)', value: (u, v) => (v == null ? '–' : v.toFixed(2)) },
      ...spec.series.map((s, i) => ({
        label: s.label,
        scale: s.scale || spec.axes[0].scale,
        stroke: s.colour || COLOURS[i % COLOURS.length],
        width: 1.5,
        points: { show: false },
        value: (u, v) => (v == null ? '–' : Number(v.toPrecision(4)).toString()),
      })),
    ],
    axes: [
      { label: 'time (ms)', labelSize: 20, size: 36 },
      ...spec.axes.map((axis, i) => ({
        scale: axis.scale, label: axis.label, labelSize: 20, size: 56,
        side: i === 0 ? 3 : 1, grid: { show: i === 0 },
      })),
      // an empty right axis on single-axis charts keeps every plot area the same width,
      // so the shared cursor lines up down the page
      ...(spec.axes.length === 1 ? [{ scale: spec.axes[0].scale, side: 1, size: 76, grid: { show: false }, ticks: { show: false }, values: () => [] }] : []),
    ],
    plugins: bands ? [bandFill(bands, spec), eventMarkers(events)] : [eventMarkers(events)],
    hooks: {
      setCursor: onCursor ? [(u) => onCursor(u)] : [],
      setScale: onZoom ? [(u, key) => { if (key === 'x') onZoom(u); }] : [],
    },
  };
  return new uPlot(opts, [time, ...spec.series.map((s) => s.values)], container);
}

/**
 * A scatter chart of points told apart by feasibility: feasible filled green circles,
 * infeasible hollow red circles. `points` = [{x, y, feasible}].
 */
export function scatterChart(container, { title, xLabel, yLabel, width, height = 220 }) {
  const opts = {
    title, width, height,
    scales: { x: { time: false }, y: { auto: true } },
    legend: { show: true, live: false },
    cursor: { drag: { x: false, y: false }, points: { size: 9 } },
    series: [
      { label: xLabel },
      { label: 'feasible', stroke: '#059669', fill: '#059669', paths: () => null,
        points: { show: true, size: 7, width: 1, fill: '#059669', stroke: '#047857' } },
      { label: 'infeasible', stroke: '#dc2626', paths: () => null,
        points: { show: true, size: 8, width: 1.5, fill: '#ffffff', stroke: '#dc2626' } },
    ],
    axes: [{ label: xLabel, labelSize: 20, size: 36 }, { label: yLabel, labelSize: 20, size: 56 }],
  };
  const chart = new uPlot(opts, [[], [], []], container);
  return {
    chart,
    setPoints(points) {
      const sorted = points.filter((p) => Number.isFinite(p.x) && Number.isFinite(p.y)).sort((a, b) => a.x - b.x);
      chart.setData([
        sorted.map((p) => p.x),
        sorted.map((p) => (p.feasible ? p.y : null)),
        sorted.map((p) => (p.feasible ? null : p.y)),
      ]);
    },
  };
}
