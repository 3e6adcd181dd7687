// Live progress for the wenosph pages: an element with data-events opens that server-sent-events
// stream; each "status" event updates the row or box whose data-job is the event's jobID (text
// only: nothing received is parsed as HTML). A job page reloads when its job ends (to show its
// plots and table). Without JavaScript the pages refresh themselves instead.
(function () {
  "use strict";
  var FINAL = { successful: true, failed: true, dismissed: true };
  var root = document.querySelector("[data-events]");
  if (!root || !window.EventSource) return;
  var es = new EventSource(root.getAttribute("data-events"));
  var reload = root.hasAttribute("data-reload-on-end");
  function set(box, name, fn) {
    var el = box.querySelector('[data-field="' + name + '"]');
    if (el) fn(el);
  }
  es.addEventListener("status", function (ev) {
    var j = JSON.parse(ev.data);
    var boxes = document.querySelectorAll("[data-job]");
    for (var k = 0; k < boxes.length; k++) {
      var box = boxes[k];
      if (box.getAttribute("data-job") !== j.jobID) continue;
      set(box, "status", function (el) { el.textContent = j.status; el.className = "status " + j.status; });
      set(box, "progress", function (el) { el.value = j.progress; el.textContent = j.progress + " %"; });
      set(box, "percent", function (el) { el.textContent = j.progress + " %"; });
      set(box, "message", function (el) { el.textContent = j.message; });
    }
    if (reload && FINAL[j.status]) {
      es.close();
      window.setTimeout(function () { window.location.reload(); }, 300);
    }
  });
  es.addEventListener("end", function () { es.close(); });
})();
