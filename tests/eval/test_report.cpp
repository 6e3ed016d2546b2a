// Tests of the evaluation report (JSON, table) and of the SVG PR plot.
#include "pprnet/core/error.h"
#include "pprnet/eval/evaluation.h"
#include "pprnet/eval/pr_plot.h"
#include "pprnet/eval/report.h"

#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <sstream>

namespace fs = std::filesystem;
using namespace pprnet;
using namespace pprnet::eval;

namespace {

/// The MacroAverageOverScenes case: two scenes, AP 1/2, MAP 1/2, F1 2/3.
EvalResult two_scene_result() {
  PoseUtils pu;
  pu.Lambda = Vec3(0.01, 0.01, 0.02).asDiagonal();
  pu.distance_threshold = 0.01;
  auto truth = [] {
    GtInstance g;
    g.occlusion_rate = 0.1;
    return g;
  };
  auto det = [](double x, double score) {
    ScoredPose d;
    d.T_world_obj.t = Vec3(x, 0, 0.001);
    d.score = score;
    return d;
  };
  return evaluate({{"s1", {truth()}, {det(0, 0.9)}}, {"s2", {truth()}, {det(0.5, 0.5)}}}, pu);
}

size_t count(const std::string& s, const std::string& needle) {
  size_t n = 0;
  for (size_t p = s.find(needle); p != std::string::npos; p = s.find(needle, p + 1)) ++n;
  return n;
}

}  // namespace

TEST(Report, JsonHasMetricsAndScenes) {
  const EvalResult r = two_scene_result();
  const auto j = to_json(r, true);
  EXPECT_NEAR(j["AP"].get<double>(), 0.5, 1e-12);
  EXPECT_NEAR(j["MAP"].get<double>(), 0.5, 1e-12);
  EXPECT_NEAR(j["F1"].get<double>(), 2.0 / 3, 1e-12);
  EXPECT_NEAR(j["R99"].get<double>(), 0.5, 1e-12);
  EXPECT_NEAR(j["R50"].get<double>(), 0.5, 1e-12);
  EXPECT_EQ(j["max_nb_results"], -1);
  EXPECT_EQ(j["num_scenes"], 2);
  ASSERT_EQ(j["scenes"].size(), 2u);
  EXPECT_EQ(j["scenes"][1]["name"], "s2");
  EXPECT_EQ(j["scenes"][1]["fp"], 0);  // at the best-F1 threshold 0.9, s2 has no positive
  EXPECT_EQ(j["scenes"][1]["fn"], 1);
  EXPECT_EQ(j["best_F1"]["score_threshold"], 0.9);
  EXPECT_TRUE(j["mean_curve"]["score"][0].is_null());  // +inf
  EXPECT_EQ(j["mean_curve"]["precision"].size(), 3u);
  EXPECT_FALSE(to_json(r).contains("mean_curve"));
}

TEST(Report, TableListsMetricsAndLimitsRows) {
  const EvalResult r = two_scene_result();
  const std::string t = format_report(r);
  EXPECT_NE(t.find("AP  0.5000"), std::string::npos) << t;
  EXPECT_NE(t.find("F1  0.6667"), std::string::npos) << t;
  EXPECT_NE(t.find("s1"), std::string::npos);
  const std::string short_t = format_report(r, 1);
  EXPECT_EQ(short_t.find("s2 "), std::string::npos) << short_t;
  EXPECT_NE(short_t.find("1 more scenes"), std::string::npos) << short_t;
}

TEST(PrPlot, StepCurveCoordinates) {
  // Default 640x480, plot area x 70..620, y 40..425: recall 0.5 → x 345,
  // precision 0.5 → y 232.5. Curve (p, r): (1, 0) (1, 0.5) (0.5, 0.5):
  // start at (70, 40), right to 345, down to 232.5.
  PrCurve c;
  c.score = {1e300, 0.9, 0.5};
  c.precision = {1, 1, 0.5};
  c.recall = {0, 0.5, 0.5};
  PrPlotOptions o;
  o.title = "AP = 0.5 <&>";
  const std::string svg = pr_curve_svg({{"mean", c}}, o);
  EXPECT_NE(svg.find("d=\"M70.0,40.0H345.0V232.5\""), std::string::npos) << svg;
  EXPECT_NE(svg.find("AP = 0.5 &lt;&amp;&gt;"), std::string::npos);
  EXPECT_NE(svg.find(">Recall<"), std::string::npos);
  EXPECT_NE(svg.find(">Precision<"), std::string::npos);
  EXPECT_NE(svg.find(">0.6<"), std::string::npos);  // tick labels
  EXPECT_EQ(svg.rfind("</svg>"), svg.size() - 7);
  EXPECT_EQ(count(svg, "<path"), 1u);
  EXPECT_EQ(count(svg, "<svg"), 1u);
  // Two series: two paths and a legend.
  const std::string two = pr_curve_svg({{"class 0", c}, {"class 1", c}});
  EXPECT_EQ(count(two, "<path"), 2u);
  EXPECT_NE(two.find(">class 1<"), std::string::npos);
}

TEST(PrPlot, LongCurvesStaySmallAndWriteIsAtomic) {
  PrCurve c;
  for (int i = 0; i <= 100000; ++i) {
    c.score.push_back(100000 - i);
    c.recall.push_back(i / 100000.0);
    c.precision.push_back(1.0 - 0.5 * i / 100000.0);
  }
  const std::string svg = pr_curve_svg({{"x", c}});
  EXPECT_LT(svg.size(), 60000u);
  const fs::path dir =
      fs::temp_directory_path() / ("pprnet_test_plot_" + std::to_string(::getpid()));
  fs::create_directories(dir);
  const std::string path = (dir / "pr.svg").string();
  write_pr_curve_svg(path, {{"x", c}});
  std::ifstream in(path);
  std::stringstream ss;
  ss << in.rdbuf();
  EXPECT_EQ(ss.str(), svg);
  int n = 0;
  for ([[maybe_unused]] const auto& e : fs::directory_iterator(dir)) ++n;
  EXPECT_EQ(n, 1);
  fs::remove_all(dir);
  PrCurve bad = c;
  bad.recall.pop_back();
  EXPECT_THROW(pr_curve_svg({{"bad", bad}}), Error);
  PrPlotOptions tiny;
  tiny.width = 50;
  EXPECT_THROW(pr_curve_svg({{"x", c}}, tiny), Error);
}
