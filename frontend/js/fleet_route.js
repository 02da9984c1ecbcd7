// Where the dashboard stands in the fleet: `/` with several suspensions is the fleet page;
// `/?suspension=WE[&session=id]` is that suspension's dashboard, on its session.

import { getFleet } from "./api_fleet.js";
import { el } from "./ui.js";

const NAME = /^[A-Za-z0-9][A-Za-z0-9_-]{0,31}$/;

/**
 * Decide what this page shows. Returns {redirected} (the fleet page is loading instead),
 * else {suspension, session, error}: the session to join (null: the demo's), and a
 * sentence when the address names no suspension this server knows.
 */
export async function fleetRoute() {
  const q = new URLSearchParams(window.location.search);
  const suspension = q.get("suspension");
  if (suspension === null) {
    let several = false;
    try {
      several = (await getFleet()).members.length > 1;
    } catch {
      several = false; // the dashboard works without the fleet
    }
    if (several) {
      window.location.replace("fleet.html");
      return { redirected: true };
    }
    return { redirected: false, suspension: null, session: null, error: null };
  }
  addFleetLink();
  if (!NAME.test(suspension)) {
    return { redirected: false, suspension: null, session: null, error: `"${suspension.slice(0, 40)}" is not a suspension name (letters, digits, - or _)` };
  }
  let session = q.get("session");
  if (!session) {
    try {
      const m = (await getFleet()).members.find((x) => x.suspension === suspension);
      if (!m) return { redirected: false, suspension, session: null, error: `no suspension ${suspension} on this server` };
      session = m.primarySession;
    } catch (err) {
      return { redirected: false, suspension, session: null, error: `the fleet could not be read: ${err.message || err}` };
    }
  }
  document.querySelector("[data-testid=fleet-link]").after(el("span", { class: "pill dashboard-suspension", "data-testid": "dashboard-suspension", title: "The suspension of this dashboard", text: suspension }));
  return { redirected: false, suspension, session, error: null };
}

/** A link back to the fleet page, beside the brand. */
function addFleetLink() {
  const brand = document.querySelector(".brand");
  if (!brand || document.querySelector("[data-testid=fleet-link]")) return;
  brand.after(el("a", { href: "fleet.html", class: "pill fleet-link", "data-testid": "fleet-link", text: "← fleet" }));
}
