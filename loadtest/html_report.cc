#include "loadtest/html_report.h"

#include <nlohmann/json.hpp>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"

namespace vton::loadtest {

extern const char kChartJs[];  // generated from vendor/chart.js/chart.min.js (CMakeLists.txt)

namespace {

std::string Escape(const std::string& s) {
  std::string out;
  for (char c : s) {
    switch (c) {
      case '<': out += "&lt;"; break;
      case '>': out += "&gt;"; break;
      case '&': out += "&amp;"; break;
      case '"': out += "&quot;"; break;
      default: out += c;
    }
  }
  return out;
}

// JSON for a <script> block: "</" cannot end the script early.
std::string ScriptJson(const nlohmann::json& j) {
  std::string s = j.dump();
  std::string out;
  for (size_t i = 0; i < s.size(); ++i) {
    if (s[i] == '<' && i + 1 < s.size() && s[i + 1] == '/') {
      out += "<\\/";
      ++i;
    } else {
      out += s[i];
    }
  }
  return out;
}

}  // namespace

std::string HtmlReport(const std::vector<LoadReport>& levels, const std::string& title) {
  std::string rows;
  for (const auto& l : levels) {
    std::string errors;
    for (const auto& [k, v] : l.errors_by_code) absl::StrAppend(&errors, k, " ", v, " ");
    rows += absl::StrFormat(
        "<tr><td>%d</td><td>%s</td><td>%.1f</td><td>%.1f</td><td>%.1f</td><td>%.1f</td><td>%.1f</td><td>%.1f</td>"
        "<td>%llu (%.1f %%)</td><td>%llu</td><td>%s</td></tr>\n",
        l.options.sessions, ScheduleName(l.options.schedule), l.options.fps, l.served_fps, l.p50_ms, l.p90_ms, l.p99_ms,
        l.p999_ms, static_cast<unsigned long long>(l.frames_dropped), 100 * l.drop_rate(),
        static_cast<unsigned long long>(l.frame_errors), errors.empty() ? "none" : Escape(errors));
  }
  const LoadReport& last = levels.back();
  nlohmann::json data;
  for (const auto& p : last.timeline) {
    data["t"].push_back(p.t_s);
    data["sessions"].push_back(p.sessions);
    data["fps"].push_back(p.served_fps);
    data["p50"].push_back(p.served_fps > 0 ? nlohmann::json(p.p50_ms) : nlohmann::json(nullptr));
    data["p99"].push_back(p.served_fps > 0 ? nlohmann::json(p.p99_ms) : nlohmann::json(nullptr));
  }
  double lo = 0;
  for (const auto& [hi, n] : last.histogram) {
    data["bins"].push_back(absl::StrFormat("%.0f-%.0f", lo, hi));
    data["counts"].push_back(n);
    lo = hi;
  }
  std::string stages;
  for (const auto& [k, v] : last.stage_median_ms) {
    absl::StrAppend(&stages, stages.empty() ? "" : ", ", k, " ", absl::StrFormat("%.2f", v), " ms");
  }
  return absl::StrCat(
      "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\"><title>", Escape(title),
      "</title>\n<style>body{font-family:sans-serif;margin:24px;max-width:1100px}table{border-collapse:collapse}"
      "td,th{border:1px solid #ccc;padding:3px 8px;text-align:right}.chart{height:300px;margin:18px 0}"
      "#status{color:#888;font-size:12px}</style>\n<script>", kChartJs,
      "</script>\n</head><body>\n<h1>", Escape(title), "</h1>\n<p>Target ", Escape(last.options.target), ", ",
      last.options.shared_channel ? "one shared channel" : "one channel per session", ", ",
      absl::StrFormat("%.1f", last.options.duration_s), " s per level (", absl::StrFormat("%.1f", last.options.warmup_s),
      " s warm-up not counted). Latency runs from the moment a frame was due to be sent to the moment its result "
      "arrived.</p>\n<table><tr><th>sessions</th><th>schedule</th><th>fps each</th><th>served fps</th><th>p50 ms</th>"
      "<th>p90 ms</th><th>p99 ms</th><th>p99.9 ms</th><th>dropped by the server</th><th>frame errors</th>"
      "<th>stream errors</th></tr>\n",
      rows, "</table>\n<p>Server stages (median, last level): ", Escape(stages),
      "</p>\n<h2>Latency over time</h2><div class=\"chart\"><canvas id=\"latency\"></canvas></div>\n"
      "<h2>Latency histogram</h2><div class=\"chart\"><canvas id=\"histogram\"></canvas></div>\n"
      "<h2>Sessions and throughput over time</h2><div class=\"chart\"><canvas id=\"load\"></canvas></div>\n"
      "<p id=\"status\">charts: not drawn</p>\n<script>\n"
      "window.onerror = function(m) { document.getElementById('status').textContent = 'error: ' + m; };\n"
      "const d = ", ScriptJson(data), ";\n",
      R"js(const opts = (y, y2) => ({animation: false, responsive: true, maintainAspectRatio: false,
  scales: Object.assign({x: {title: {display: true, text: 'seconds'}}, y: {title: {display: true, text: y}, beginAtZero: true}},
    y2 ? {y2: {position: 'right', title: {display: true, text: y2}, beginAtZero: true, grid: {drawOnChartArea: false}}} : {})});
new Chart(document.getElementById('latency'), {type: 'line', data: {labels: d.t, datasets: [
  {label: 'p50', data: d.p50, borderColor: '#1f77b4', pointRadius: 0, spanGaps: true},
  {label: 'p99', data: d.p99, borderColor: '#d62728', pointRadius: 0, spanGaps: true}]}, options: opts('ms')});
new Chart(document.getElementById('histogram'), {type: 'bar', data: {labels: d.bins, datasets: [
  {label: 'results', data: d.counts, backgroundColor: '#1f77b4'}]},
  options: {animation: false, responsive: true, maintainAspectRatio: false,
    scales: {x: {title: {display: true, text: 'latency (ms)'}}, y: {title: {display: true, text: 'results'}}}}});
new Chart(document.getElementById('load'), {type: 'line', data: {labels: d.t, datasets: [
  {label: 'sessions', data: d.sessions, borderColor: '#2ca02c', stepped: true, pointRadius: 0, yAxisID: 'y'},
  {label: 'frames/s served', data: d.fps, borderColor: '#ff7f0e', pointRadius: 0, yAxisID: 'y2'}]},
  options: opts('sessions', 'frames/s')});
if (!document.getElementById('status').textContent.startsWith('error')) {
  document.getElementById('status').textContent = 'charts: 3 drawn';
}
</script>
</body></html>
)js");
}

}  // namespace vton::loadtest
