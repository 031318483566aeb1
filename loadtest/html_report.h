#pragma once

#include <string>
#include <vector>

#include "loadtest/load_run.h"

namespace vton::loadtest {

// A standalone HTML page of a run: the summary table of every level and three plots of
// the last one -- latency over time (p50, p99 per second), the latency histogram, and
// sessions and throughput over time -- drawn by Chart.js, which is embedded in the page
// (loadtest/vendor/chart.js, MIT): it opens with no network. When the charts are drawn
// the page's #status element says "charts: 3 drawn"; a script error replaces it with
// "error: ..." (what the headless-browser test reads).
std::string HtmlReport(const std::vector<LoadReport>& levels, const std::string& title);

}  // namespace vton::loadtest
