#define DOCTEST_CONFIG_IMPLEMENT_WITH_MAIN
#include <doctest/doctest.h>

#include <bboxpred/csv.hpp>
#include <bboxpred/metrics.hpp>
#include <bboxpred/oriented_iou.hpp>

#include <algorithm>
#include <charconv>
#include <cmath>
#include <cstdlib>
#include <random>
#include <string>

using namespace bboxpred;
using OBox = OrientedBox3<double>;
using V3 = Eigen::Vector3d;

namespace {

const double kPi = 3.14159265358979323846;

double cell(const CsvTable& t, std::size_t r, const char* name) {
  const std::size_t c = t.requireColumn(name);
  const std::string& s = t.rows[r][c];
  double v = 0;
  const auto res = std::from_chars(s.data(), s.data() + s.size(), v);
  if (res.ec != std::errc() || res.ptr != s.data() + s.size())
    throw Error(t.where(r, c) + ": not a number: '" + s + "'");
  return v;
}

struct CaseCheck {
  std::size_t cases = 0;
  double maxIouError = 0;
  double maxVolumeError = 0;
  std::string worst;
};

/// Compares orientedIou with the expected values of a CSV written by
/// tools/oriented_iou_ref.py.
CaseCheck checkCases(const std::string& path) {
  const CsvTable t = readCsv(path);
  CaseCheck out;
  for (std::size_t r = 0; r < t.rows.size(); ++r) {
    const OBox a(V3(cell(t, r, "ax"), cell(t, r, "ay"), cell(t, r, "az")),
                 V3(cell(t, r, "aw"), cell(t, r, "ah"), cell(t, r, "ad")), cell(t, r, "ayaw"));
    const OBox b(V3(cell(t, r, "bx"), cell(t, r, "by"), cell(t, r, "bz")),
                 V3(cell(t, r, "bw"), cell(t, r, "bh"), cell(t, r, "bd")), cell(t, r, "byaw"));
    const int axis = static_cast<int>(cell(t, r, "vertical_axis"));
    const double iou = orientedIou(a, b, axis);
    const double ab = orientedIou(b, a, axis);
    const double vol = orientedIntersectionVolume(a, b, axis);
    const double e = std::abs(iou - cell(t, r, "iou"));
    const double ev = std::abs(vol - cell(t, r, "intersection"));
    CHECK_MESSAGE(e <= 1e-6, t.where(r, 0), " ", t.rows[r][0], ": ", iou, " vs ",
                  cell(t, r, "iou"));
    CHECK_MESSAGE(ev <= 1e-6, t.where(r, 0), " intersection ", vol, " vs ",
                  cell(t, r, "intersection"));
    CHECK(std::abs(iou - ab) <= 1e-12);
    CHECK(iou >= 0.0);
    CHECK(iou <= 1.0);
    if (e > out.maxIouError) {
      out.maxIouError = e;
      out.worst = t.rows[r][0] + " at " + t.where(r, 0);
    }
    out.maxVolumeError = std::max(out.maxVolumeError, ev);
    ++out.cases;
  }
  return out;
}

bool pythonWithScipy() {
  if (std::getenv("BBOXPRED_NO_PYTHON")) return false;
  return std::system("/usr/bin/python3 -c 'import numpy, scipy.spatial, scipy.optimize' "
                     ">/dev/null 2>&1") == 0;
}

OBox box(double x, double y, double z, double w, double h, double d, double yaw) {
  return OBox(V3(x, y, z), V3(w, h, d), yaw);
}

}  // namespace

TEST_CASE("hand-computed oriented IoU") {
  // A unit cube and the same cube turned 45 degrees about y: the footprint
  // intersection is a regular octagon of area 2 (sqrt 2 - 1).
  const OBox a = box(0, 0, 0, 1, 1, 1, 0);
  const OBox b = box(0, 0, 0, 1, 1, 1, kPi / 4);
  const double oct = 2 * (std::sqrt(2.0) - 1);
  CHECK(footprintIntersectionArea(a, b) == doctest::Approx(oct).epsilon(1e-14));
  CHECK(orientedIou(a, b) == doctest::Approx(oct / (2 - oct)).epsilon(1e-14));
  // Half height overlap: b shifted up by 0.5 -> intersection halves.
  const OBox c = box(0, 0.5, 0, 1, 1, 1, kPi / 4);
  CHECK(orientedIntersectionVolume(a, c) == doctest::Approx(oct / 2).epsilon(1e-14));
  // 2 x 1 footprint turned 90 degrees over itself: a 1 x 1 cross centre.
  const OBox d = box(0, 0, 0, 2, 1, 1, 0);
  const OBox e = box(0, 0, 0, 2, 1, 1, kPi / 2);
  CHECK(orientedIntersectionVolume(d, e) == doctest::Approx(1.0).epsilon(1e-14));
  CHECK(orientedIou(d, e) == doctest::Approx(1.0 / 3.0).epsilon(1e-14));
  // ... and with w, d swapped it is the same box.
  const OBox f = box(0, 0, 0, 1, 1, 2, kPi / 2);
  CHECK(orientedIou(d, f) == doctest::Approx(1.0).epsilon(1e-14));
  // Rotation direction: R_y(yaw) maps the width axis x to (cos, 0, -sin). A 4 x 0.2
  // plank turned by +30 degrees has its end near (cos 30, 0, -sin 30) * 1.9.
  const OBox plank = box(0, 0, 0, 4, 1, 0.2, kPi / 6);
  const OBox probePos = box(1.9 * std::cos(kPi / 6), 0, -1.9 * std::sin(kPi / 6), 0.05, 1, 0.05, 0);
  const OBox probeNeg = box(1.9 * std::cos(kPi / 6), 0, 1.9 * std::sin(kPi / 6), 0.05, 1, 0.05, 0);
  CHECK(orientedIntersectionVolume(plank, probePos) > 0.0);
  CHECK(orientedIntersectionVolume(plank, probeNeg) == 0.0);
}

TEST_CASE("oriented IoU reduces to the axis-aligned IoU at yaw 0, any vertical axis") {
  std::mt19937_64 rng(7);
  std::uniform_real_distribution<double> c(-1, 1), s(0.1, 2);
  for (int i = 0; i < 500; ++i) {
    Eigen::Matrix<double, 6, 1> p, q;
    p << c(rng), c(rng), c(rng), s(rng), s(rng), s(rng);
    q << c(rng), c(rng), c(rng), s(rng), s(rng), s(rng);
    const OBox a(p.head<3>(), p.tail<3>(), 0.0), b(q.head<3>(), q.tail<3>(), 0.0);
    for (int axis = 0; axis < 3; ++axis) CHECK(orientedIou(a, b, axis) == doctest::Approx(iou3(p, q)).epsilon(1e-12));
    // A quarter turn with the footprint sizes swapped describes the same box.
    OBox b2(q.head<3>(), V3(q(5), q(4), q(3)), kPi / 2);
    CHECK(orientedIou(a, b2, 1) == doctest::Approx(iou3(p, q)).epsilon(1e-12).scale(1e-12));
  }
}

TEST_CASE("oriented IoU properties") {
  std::mt19937_64 rng(11);
  std::uniform_real_distribution<double> c(-1.5, 1.5), s(0.1, 2), y(-kPi, kPi), big(-1e3, 1e3);
  for (int i = 0; i < 1000; ++i) {
    const int axis = i % 3;
    const OBox a = box(c(rng), c(rng), c(rng), s(rng), s(rng), s(rng), y(rng));
    const OBox b = box(c(rng), c(rng), c(rng), s(rng), s(rng), s(rng), y(rng));
    const double q = orientedIou(a, b, axis);
    CHECK(q >= 0.0);
    CHECK(q <= 1.0);
    CHECK(std::abs(q - orientedIou(b, a, axis)) <= 1e-12);
    CHECK(orientedIou(a, a, axis) == doctest::Approx(1.0).epsilon(1e-12));
    // Common translation.
    const V3 shift(big(rng), big(rng), big(rng));
    OBox at = a, bt = b;
    at.center += shift;
    bt.center += shift;
    CHECK(std::abs(orientedIou(at, bt, axis) - q) <= 1e-9);
    // Turning both boxes by pi about their own centres changes nothing (a box is
    // symmetric), nor does a common rotation about the vertical axis through a's centre.
    OBox ar = a, br = b;
    ar.yaw += kPi;
    br.yaw += kPi;
    CHECK(std::abs(orientedIou(ar, br, axis) - q) <= 1e-12);
    const double phi = y(rng);
    const int u = (axis + 1) % 3, v = (axis + 2) % 3;
    const double du = b.center(u) - a.center(u), dv = b.center(v) - a.center(v);
    OBox ac = a, bc = b;
    ac.yaw += phi;
    bc.yaw += phi;
    bc.center(u) = a.center(u) + std::cos(phi) * du - std::sin(phi) * dv;
    bc.center(v) = a.center(v) + std::sin(phi) * du + std::cos(phi) * dv;
    CHECK(std::abs(orientedIou(ac, bc, axis) - q) <= 1e-12);
  }
}

TEST_CASE("oriented IoU: degenerate and touching boxes are defined") {
  const OBox a = box(0, 0, 0, 1, 1, 1, 0.3);
  CHECK(orientedIou(a, box(0, 0, 0, 0, 1, 1, 0.3)) == 0.0);
  CHECK(orientedIou(a, box(0, 0, 0, 1, -1, 1, 0.3)) == 0.0);
  CHECK(orientedIou(box(0, 0, 0, 0, 0, 0, 0), box(0, 0, 0, 0, 0, 0, 0)) == 0.0);
  // Touching along y (vertical), and along a footprint face.
  CHECK(orientedIou(a, box(0, 1, 0, 1, 1, 1, 0.3)) == 0.0);
  const double cx = std::cos(0.3), sx = -std::sin(0.3);  // width axis direction (x, z)
  const double q = orientedIou(a, box(cx, 0, sx, 1, 1, 1, 0.3));
  CHECK(q >= 0.0);
  CHECK(q <= 1e-12);
  // Tiny but positive sizes give a finite value.
  const OBox tiny = box(0, 0, 0, 1e-300, 1e-300, 1e-300, 0.1);
  const double qt = orientedIou(tiny, tiny);
  CHECK(std::isfinite(qt));
  CHECK(qt >= 0.0);
  CHECK(qt <= 1.0);
}

TEST_CASE("oriented IoU in float") {
  const OrientedBox3<float> a(Eigen::Vector3f(0, 0, 0), Eigen::Vector3f(1, 1, 1), 0.0f);
  const OrientedBox3<float> b(Eigen::Vector3f(0, 0, 0), Eigen::Vector3f(1, 1, 1), float(kPi / 4));
  const float oct = 2 * (std::sqrt(2.0f) - 1);
  CHECK(orientedIou(a, b) == doctest::Approx(oct / (2 - oct)).epsilon(1e-6));
}

TEST_CASE("oriented IoU matches the scipy half-space reference: committed cases") {
  const CaseCheck r = checkCases(std::string(BBOXPRED_FIXTURE_DIR) + "/oriented_iou_cases.csv");
  CHECK(r.cases >= 100);
  MESSAGE("golden: ", r.cases, " cases, max IoU error ", r.maxIouError,
          ", max intersection error ", r.maxVolumeError, " m^3 (worst: ", r.worst, ")");
}

TEST_CASE("oriented IoU matches the scipy half-space reference: live cases") {
  if (!pythonWithScipy()) {
    MESSAGE("skipped: /usr/bin/python3 with numpy and scipy not available");
    return;
  }
  const std::string out = std::string(BBOXPRED_LIVE_FIXTURE_DIR) + "/oriented_iou_cases_live.csv";
  const std::string cmd = "/usr/bin/python3 '" + std::string(BBOXPRED_SOURCE_DIR) +
                          "/tools/oriented_iou_ref.py' --seed 424242 --count 1020 --out '" + out +
                          "'";
  REQUIRE_MESSAGE(std::system(cmd.c_str()) == 0, "failed: ", cmd);
  const CaseCheck r = checkCases(out);
  CHECK(r.cases == 1020);
  MESSAGE("live: ", r.cases, " cases, max IoU error ", r.maxIouError,
          ", max intersection error ", r.maxVolumeError, " m^3 (worst: ", r.worst, ")");
}
