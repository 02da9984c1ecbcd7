// The shapes of GET /api/compare (server/schemas_compare.py: CompareResult), split from
// api.js, which imports them and alone knows the URL.

/** A number the wire writes as null when it is NaN or infinite. */
const num = (x) => (typeof x === "number" && Number.isFinite(x) ? x : null);

/** A ComplexMatrix {re, im} of any rank 3 shape as {magnitude, phase_deg}. */
function magPhase(r) {
  const map3 = (f) => r.re.map((row, i) => row.map((col, j) => col.map((re, k) => f(re, r.im[i][j][k]))));
  return {
    magnitude: map3((re, im) => Math.hypot(re, im)),
    phase_deg: map3((re, im) => (Math.atan2(im, re) * 180) / Math.PI),
  };
}

function decodeSide(s) {
  return {
    id: s.id,
    name: s.name || s.id,
    suspension: s.suspension,
    sample_rate_hz: s.sample_rate_hz,
    order: s.order,
    inputs: s.inputs,
    outputs: s.outputs,
    hsv: s.hankel_singular_values,
    modes: s.modes.map((md) => ({ index: md.index, frequency_hz: num(md.frequency_hz), damping_ratio: num(md.damping_ratio), is_real: md.is_real, states: md.states })),
    // (common outputs, common inputs, freq) and (states, common inputs, freq)
    response: magPhase(s.response),
    modal: magPhase(s.modal_response),
  };
}

const unmatched = (u) => ({ index: u.index, frequency_hz: num(u.frequency_hz), damping_ratio: num(u.damping_ratio), is_real: u.is_real });

/** CompareResult as the Compare panel uses it. */
export function decodeComparison(body) {
  return {
    a: decodeSide(body.a),
    b: decodeSide(body.b),
    inputs: body.common_inputs,
    outputs: body.common_outputs,
    differences: body.differences,
    freq_hz: body.freq_hz,
    max_cost: body.max_cost,
    pairs: body.pairs.map((p) => ({
      a: p.a,
      b: p.b,
      frequency_a_hz: num(p.frequency_a_hz),
      frequency_b_hz: num(p.frequency_b_hz),
      frequency_difference_percent: num(p.frequency_difference_percent),
      damping_a: num(p.damping_a),
      damping_b: num(p.damping_b),
      damping_difference: num(p.damping_difference),
      mac: num(p.mac),
    })),
    unmatched_a: body.unmatched_a.map(unmatched),
    unmatched_b: body.unmatched_b.map(unmatched),
  };
}
