// uPlot helpers: synchronised time charts with event markers, and scatter plots.
/* global uPlot */

export const COLOURS = ['#2563eb', '#dc2626', '#059669', '#d97706', '#7c3aed', '#0891b2'];

const EVENT_COLOURS = {
  unlock: '#64748b', release: '#059669', switch: '#d97706', valve: '#94a3b8',
  stop: '#7c3aed', reopen: '#0891b2', contact: '#dc2626',
};

/** Draw the run's events as labelled vertical lines (x in the chart's own time unit). */
function eventMarkers(events) {
  return {
    hooks: {
      draw: [(u) => {
        const { ctx, bbox } = u;
        ctx.save();
        ctx.font = `${10 * devicePixelRatio}px system-ui, sans-serif`;
        ctx.textBaseline = 'top';
        let row = 0;
        let lastX = -Infinity;
        for (const ev of events) {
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

/**
 * One time chart. `spec` = {title, series: [{label, values, scale?, colour?}], axes:
 * [{scale, label}]}. Charts with the same `syncKey` share the cursor.
 */
export function timeChart(container, time, spec, { events = [], syncKey, width, onCursor, onZoom }) {
  const scales = { x: { time: false } };
  for (const axis of spec.axes) scales[axis.scale] = { auto: true };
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
    plugins: [eventMarkers(events)],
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
