// The explorer page's first script (issue 17): it asks for the page's data as soon as the head is read,
// before the stylesheet and the deferred scripts, so that the server works while the browser loads the
// rest; explore.js picks the answers up from window.exploreRequests.
"use strict";

(() => {
  const token = new URLSearchParams(location.search).get("token") || "";
  window.exploreRequests = ["/api/run", "/api/paths", "/api/city"].map((path) => {
    const request = fetch(path, { headers: { "X-Explore-Token": token } });
    request.catch(() => {});   // explore.js reports a failure
    return request;
  });
})();
