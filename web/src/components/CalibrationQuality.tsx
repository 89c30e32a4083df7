// The calibration quality of a session calibrated from raw device recordings: the residuals
// per device and the server's warnings for those past its limits.
import type { SessionRecord } from "../api/types";
import { calibrationRows, flagged } from "../lib/calibration";
import { fmtNumber } from "../lib/format";

export function CalibrationQuality({ session }: { session: SessionRecord | undefined }) {
  const rows = calibrationRows(session?.meta);
  if (rows.length === 0) return null;
  const n = flagged(rows);
  return (
    <section className="card" aria-labelledby="calibration-title" data-testid="calibration-quality">
      <h2 id="calibration-title">Calibration quality</h2>
      <p className={n ? "calibration-summary calibration-warn" : "calibration-summary"} role="status">
        {n
          ? `${n} device${n > 1 ? "s" : ""} to check: see the notes below.`
          : "Calibrated from the raw devices; every residual is within its limit."}
      </p>
      <div className="table-wrap">
        <table className="table calibration-table">
          <caption className="sr-only">Calibration residuals per device</caption>
          <thead>
            <tr>
              <th scope="col">Device</th>
              <th scope="col">
                Gravity axis <span className="unit">(°)</span>
              </th>
              <th scope="col">
                Heading spread <span className="unit">(°)</span>
              </th>
              <th scope="col">
                <abbr title="the insole's load in single support, in body weights">Body-weight ratio</abbr>
              </th>
              <th scope="col">
                Quiet stance <span className="unit">(%)</span>
              </th>
              <th scope="col">Clock</th>
              <th scope="col">Check</th>
            </tr>
          </thead>
          <tbody>
            {rows.map((r) => (
              <tr key={r.device} data-device={r.device} className={r.warnings.length ? "row-warn" : undefined}>
                <th scope="row">{r.label}</th>
                <td>{fmtNumber(r.gravityAxisDeg, 2)}</td>
                <td>{fmtNumber(r.headingSpreadDeg, 1)}</td>
                <td>{fmtNumber(r.bodyWeightRatio, 2)}</td>
                <td>{r.quietStanceShare === null ? "–" : fmtNumber(100 * r.quietStanceShare, 0)}</td>
                <td>
                  {fmtNumber(r.clockOffsetMs, 1)} ms · {fmtNumber(r.clockDriftPpm, 1)} ppm
                  {r.clockMethod && <span className="unit"> ({r.clockMethod})</span>}
                  {r.clockSpreadMs !== null && (
                    <span className="unit clock-spread">
                      {" "}
                      ± {fmtNumber(r.clockSpreadMs, 1)} ms over {r.clockEvents ?? "–"} events
                    </span>
                  )}
                </td>
                <td>
                  {r.warnings.length ? (
                    <ul className="notes calibration-warnings">
                      {r.warnings.map((w) => (
                        <li key={w}>{w}</li>
                      ))}
                    </ul>
                  ) : (
                    <span className="chip chip-succeeded">ok</span>
                  )}
                </td>
              </tr>
            ))}
          </tbody>
        </table>
      </div>
    </section>
  );
}
