// The report's plots (html_report.cpp embeds this file and uPlot): reads the JSON of
// #report-data and draws each [data-figure] container. Every plot is registered in
// window.ironcalPlots with how many points it drew, for the browser test.
"use strict";
(function () {
  const data = JSON.parse(document.getElementById("report-data").textContent);
  const plots = (window.ironcalPlots = []);
  // Time order as colour (viridis, dark = early): 8 bins of the displayed samples.
  const TIME_COLOURS = ["#440154", "#46327e", "#365c8d", "#277f8e", "#1fa187", "#4ac16d", "#a0da39", "#fde725"];
  const SERIES = { raw: "#c0392b", cal: "#1f6fb2", gyro: "#555", truth: "#2e8b57", expected: "#999" };
  const METHOD_COLOURS = ["#1f6fb2", "#d35400", "#8e44ad", "#2e8b57", "#c0392b", "#7f8c8d"];
  const WIDTH = 340, SMALL = 210, WIDE = 660, HEIGHT = 260;

  function container(fig, title) {
    const div = document.createElement("div");
    div.className = "plot";
    div.dataset.plot = title;
    fig.appendChild(div);
    return div;
  }

  function countPoints(seriesData) {
    let n = 0;
    for (const s of seriesData) for (const v of s) if (v !== null && v !== undefined) n++;
    return n;
  }

  function register(title, u, ySeries) {
    const n = countPoints(ySeries);
    u.root.dataset.points = String(n);
    plots.push({ title: title, points: n, canvas: u.ctx.canvas, bbox: u.bbox });
  }

  // Shades the χ²-rejected spans and the segment used, and marks the changes of the distortion.
  function shadingHook(shading) {
    return (u) => {
      const ctx = u.ctx, top = u.bbox.top, h = u.bbox.height;
      const x = (t) => u.valToPos(t, "x", true);
      ctx.save();
      if (shading.segment_used) {
        ctx.fillStyle = "rgba(46,139,87,0.08)";
        ctx.fillRect(x(shading.segment_used[0]), top, x(shading.segment_used[1]) - x(shading.segment_used[0]), h);
      }
      ctx.fillStyle = "rgba(231,76,60,0.25)";
      for (const [a, b] of shading.rejected) ctx.fillRect(x(a), top, Math.max(x(b) - x(a), 1), h);
      ctx.strokeStyle = "rgba(142,68,173,0.9)";
      ctx.lineWidth = 2;
      ctx.setLineDash([6, 4]);
      for (const t of shading.changes) {
        ctx.beginPath();
        ctx.moveTo(x(t), top);
        ctx.lineTo(x(t), top + h);
        ctx.stroke();
      }
      ctx.restore();
    };
  }

  // A time series plot: ys = [{label, values, colour, points}], optional shading.
  function timePlot(fig, title, t, ys, yLabel, shading) {
    const series = [{ label: "t (s)" }].concat(
      ys.map((s) => ({
        label: s.label,
        stroke: s.colour,
        width: s.points ? 0 : 1.2,
        paths: s.points ? () => null : undefined,
        points: s.points ? { show: true, size: 2.5, fill: s.colour, stroke: s.colour } : { show: false },
        spanGaps: false,
      }))
    );
    const opts = {
      title: title, width: WIDE, height: HEIGHT, series: series,
      scales: { x: { time: false } },
      axes: [{ label: "time (s)" }, { label: yLabel }],
      hooks: shading ? { drawClear: [shadingHook(shading)] } : {},
    };
    const values = ys.map((s) => s.values);
    const u = new uPlot(opts, [t].concat(values), container(fig, title));
    register(title, u, values);
  }

  // Scatter of (xs, ys) coloured by time order, on equal axes of half-width `radius` (or the
  // ranges [[x0, x1], [y0, y1]]; null: the data's).
  function scatterPlot(fig, title, xs, ys, labels, radius, circle, size) {
    const n = xs.length, bins = TIME_COLOURS.length;
    const order = xs.map((_, i) => i).filter((i) => xs[i] !== null && ys[i] !== null).sort((a, b) => xs[a] - xs[b]);
    const x = order.map((i) => xs[i]);
    const cols = TIME_COLOURS.map((_, b) => order.map((i) => (Math.floor((i * bins) / Math.max(n, 1)) === b ? ys[i] : null)));
    const series = [{ label: labels[0] }].concat(
      TIME_COLOURS.map((c, b) => ({
        label: "time " + (b + 1) + "/" + bins, stroke: c, paths: () => null,
        points: { show: true, size: 3, fill: c, stroke: c },
      }))
    );
    const range = (axis) => (u, lo, hi) => (Array.isArray(radius) ? radius[axis] : radius ? [-radius, radius] : [lo, hi]);
    const opts = {
      title: title, width: size || WIDTH, height: size || WIDTH, series: series, legend: { show: false },
      scales: { x: { time: false, range: range(0) }, y: { range: range(1) } },
      axes: [{ label: labels[0] }, { label: labels[1] }],
      cursor: { show: false },
      hooks: circle ? { drawClear: [circleHook(circle)] } : {},
    };
    const u = new uPlot(opts, [x].concat(cols), container(fig, title));
    register(title, u, cols);
  }

  // The outline of the sphere of radius r a perfect calibration puts every sample on.
  function circleHook(r) {
    return (u) => {
      const ctx = u.ctx, cx = u.valToPos(0, "x", true), cy = u.valToPos(0, "y", true);
      ctx.save();
      ctx.strokeStyle = SERIES.expected;
      ctx.setLineDash([4, 4]);
      ctx.beginPath();
      ctx.ellipse(cx, cy, Math.abs(u.valToPos(r, "x", true) - cx), Math.abs(u.valToPos(r, "y", true) - cy), 0, 0, 2 * Math.PI);
      ctx.stroke();
      ctx.restore();
    };
  }

  function maxAbs(arrays) {
    let m = 0;
    for (const a of arrays) for (const v of a) if (v !== null) m = Math.max(m, Math.abs(v));
    return 1.05 * m || 1;
  }

  const PROJECTIONS = [[0, 1, "x", "y"], [0, 2, "x", "z"], [1, 2, "y", "z"]];

  function projections(fig, xyz, what, circle, size) {
    const r = maxAbs(xyz);
    for (const [a, b, la, lb] of PROJECTIONS)
      scatterPlot(fig, what + ": " + la + "–" + lb, xyz[a], xyz[b], [la, lb], r, circle, size);
  }

  // Heading in [0, 360): no line across the wrap.
  function breakWraps(values) {
    return values.map((v, i) => (i > 0 && v !== null && values[i - 1] !== null && Math.abs(v - values[i - 1]) > 180 ? null : v));
  }

  function drawReport(run, figures) {
    const expected = run.field.expected;
    for (const fig of figures) {
      const kind = fig.dataset.figure;
      if (kind === "sphere") {
        projections(fig, run.raw, "before", null);
        projections(fig, run.cal, "after", expected);
      } else if (kind === "coverage") {
        scatterPlot(fig, "field direction in body axes (azimuth, elevation)", run.coverage.azimuth, run.coverage.elevation,
          ["azimuth (°)", "elevation (°)"], null, null);
      } else if (kind === "field") {
        const f = [{ label: "|m| raw", values: run.field.raw, colour: SERIES.raw }, { label: "|m| calibrated", values: run.field.cal, colour: SERIES.cal }];
        if (expected !== null) f.push({ label: "|m| of the estimated field", values: run.t.map(() => expected), colour: SERIES.expected });
        timePlot(fig, "field magnitude", run.t, f, "|m|", run.shading);
        const d = [{ label: "dip raw", values: run.dip.raw, colour: SERIES.raw, points: true }, { label: "dip calibrated", values: run.dip.cal, colour: SERIES.cal, points: true }];
        if (run.dip.expected !== null) d.push({ label: "estimated inclination", values: run.t.map(() => run.dip.expected), colour: SERIES.expected });
        timePlot(fig, "dip angle (at rest and slow motion)", run.t, d, "dip (°)", run.shading);
      } else if (kind === "heading") {
        const h = run.heading;
        const hs = [{ label: "magnetometer", values: breakWraps(h.magnetometer), colour: SERIES.cal },
          { label: "gyro-integrated", values: breakWraps(h.gyro), colour: SERIES.gyro }];
        const es = [{ label: "magnetometer − gyro", values: h.error_gyro, colour: SERIES.gyro }];
        if (h.truth) {
          hs.push({ label: "ground truth", values: breakWraps(h.truth), colour: SERIES.truth });
          es.push({ label: "magnetometer − ground truth", values: h.error_truth, colour: SERIES.truth });
        }
        if (run.gyro_note) {  // no gyro attitude: the magnetometer heading alone
          const p = document.createElement("p");
          p.className = "note";
          p.textContent = "No gyro-integrated heading: " + run.gyro_note;
          fig.appendChild(p);
        }
        timePlot(fig, "heading", run.t, hs, "heading (°)", run.shading);
        timePlot(fig, "heading error", run.t, es, "error (°)", run.shading);
      } else if (kind === "sphere-cal") {
        projections(fig, run.cal, run.name, expected, SMALL);
      }
    }
  }

  function drawCompare(runs) {
    if (!runs.length) return;
    for (const fig of document.querySelectorAll("[data-figure=sphere-cal]")) drawReport(runs[Number(fig.dataset.run)], [fig]);
    const colour = (i) => METHOD_COLOURS[i % METHOD_COLOURS.length];
    const field = [{ label: "raw", values: runs[0].field.raw, colour: "#bbb" }].concat(
      runs.map((r, i) => ({ label: r.name, values: r.field.cal, colour: colour(i) })));
    const heading = runs.map((r, i) => ({ label: r.name, values: r.heading.error_gyro, colour: colour(i) }));
    for (const fig of document.querySelectorAll("[data-figure=field-compare]")) timePlot(fig, "field magnitude", runs[0].t, field, "|m|", null);
    for (const fig of document.querySelectorAll("[data-figure=heading-compare]"))
      timePlot(fig, "magnetometer − gyro heading", runs[0].t, heading, "error (°)", null);
  }

  // A log calibrate refused: what can be drawn without a calibration.
  function drawRefused(run, figures) {
    for (const fig of figures) {
      const kind = fig.dataset.figure;
      if (kind === "raw-sphere") {
        projections(fig, run.raw, "raw", null);
      } else if (kind === "raw-field") {
        timePlot(fig, "field magnitude (raw)", run.t, [{ label: "|m| raw", values: run.field.raw, colour: SERIES.raw }], "|m|", null);
      } else if (kind === "gyro") {
        const g = run.gyro;
        timePlot(fig, "gyro rates", g.t, ["x", "y", "z"].map((a, i) => ({ label: "ω" + a, values: g[a], colour: METHOD_COLOURS[i] })),
          "rate (°/s)", null);
      } else if (kind === "attitude") {
        const a = run.attitude;
        timePlot(fig, "heading and tilt from the gyros", a.t, [
          { label: "heading (gyros, from an arbitrary origin)", values: breakWraps(a.heading), colour: SERIES.gyro },
          { label: "tilt from the start", values: a.tilt, colour: SERIES.cal }], "angle (°)", null);
        const tiltMax = Math.max(90, ...a.tilt.filter((v) => v !== null));
        scatterPlot(fig, "attitudes reached (heading, tilt)", a.heading, a.tilt, ["heading (°)", "tilt (°)"], [[-180, 180], [-5, tiltMax]], null);
      }
    }
  }

  if (data.kind === "compare") drawCompare(data.runs);
  else if (data.kind === "refused") drawRefused(data.runs[0], document.querySelectorAll("[data-figure]"));
  else drawReport(data.runs[0], document.querySelectorAll("[data-figure]"));
  document.body.dataset.ready = "1";
})();
