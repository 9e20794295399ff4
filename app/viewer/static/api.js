// Calls to the service's own routes (same origin). Every failure becomes a Problem: the
// service's problem+json when it sent one, otherwise a problem written here that says so.

export class Problem extends Error {
  constructor(problem, route) {
    super(problem.detail || problem.title || "request failed");
    this.problem = problem;
    this.route = route;
  }
}

let apiKey = "";
export function setKey(key) { apiKey = key.trim(); }

export async function post(route, body) {
  const headers = { "Content-Type": "application/json", Accept: "application/json" };
  if (apiKey) headers["X-API-Key"] = apiKey;
  let response;
  try {
    response = await fetch(route, { method: "POST", headers, body: JSON.stringify(body) });
  } catch (error) {
    throw new Problem({ title: "The service did not answer", detail: String(error) }, route);
  }
  const text = await response.text();
  let data = null;
  try { data = JSON.parse(text); } catch { /* not JSON: reported below */ }
  if (!response.ok) {
    throw new Problem(data && typeof data === "object" ? data
      : { title: `HTTP ${response.status}`, status: response.status, detail: text.slice(0, 500) },
      route);
  }
  if (data === null) {
    throw new Problem({ title: "Not JSON", detail: `${route} answered: ${text.slice(0, 200)}` }, route);
  }
  return data;
}
