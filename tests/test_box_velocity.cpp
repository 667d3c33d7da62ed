#define DOCTEST_CONFIG_IMPLEMENT_WITH_MAIN
#include <bboxpred/box.hpp>
#include <bboxpred/velocity.hpp>

#include <doctest/doctest.h>

using namespace bboxpred;

TEST_CASE("Box3 corners, extent and volume") {
  const Box3d b(Eigen::Vector3d(1, 2, 3), Eigen::Vector3d(2, 4, 6));
  CHECK(b.min() == Eigen::Vector3d(0, 0, 0));
  CHECK(b.max() == Eigen::Vector3d(2, 4, 6));
  CHECK(b.volume() == 48);
  CHECK(b.isValid());
  const auto c = b.corners();
  CHECK(c.col(0) == b.min());
  CHECK(c.col(7) == b.max());
  CHECK(c.col(5) == Eigen::Vector3d(2, 0, 6));  // bits 0 and 2: x and z at the max side
  CHECK(Box3d::fromMinMax(b.min(), b.max()).toVector() == b.toVector());
  CHECK(Box3d::fromVector(b.toVector()).center == b.center);
  CHECK(!Box3d(b.center, Eigen::Vector3d(1, 0, 1)).isValid());
  CHECK(!Box3d(Eigen::Vector3d(NAN, 0, 0), b.size).isValid());
}

TEST_CASE("Box3 from joints: the JTA padding and numpy's rounding") {
  Eigen::Matrix<double, 3, 3> joints;
  joints << 0.0, 1.0, 0.5,  //
      -1.0, 0.7, 0.0,       //
      10.0, 10.4, 10.2;
  const Box3d b = Box3d::fromPoints(joints);
  // extent (1, 1.7, 0.4) padded by (10 %, 15 %, 10 %): (1.1, 1.955, 0.44)
  CHECK(b.size(0) == doctest::Approx(1.1).epsilon(1e-12));
  CHECK(b.size(1) == doctest::Approx(1.955).epsilon(1e-12));
  CHECK(b.size(2) == doctest::Approx(0.44).epsilon(1e-12));
  // centre = padded min + rounded size / 2, rounded to 4 decimals
  CHECK(b.center(0) == doctest::Approx(0.5));
  CHECK(b.center(1) == doctest::Approx(-0.15));
  CHECK(b.center(2) == doctest::Approx(10.2));
  const Box3d raw = Box3d::fromPoints(joints, Eigen::Vector3d::Zero(), -1);
  CHECK(raw.size(1) == doctest::Approx(1.7));
  // half to even, as np.round: 0.00005 * 1e4 = 0.5 -> 0
  Eigen::Matrix<double, 3, 2> tiny;
  tiny << 0, 0.0001, 0, 0.0001, 0, 0.0001;
  CHECK(Box3d::fromPoints(tiny, Eigen::Vector3d::Zero()).center(0) == 0.0);
}

TEST_CASE("velocities and integration round-trip") {
  Eigen::Matrix<double, 6, Eigen::Dynamic> track(6, 4);
  for (int t = 0; t < 4; ++t) track.col(t) << 1.0 * t, 0.5, 10 - 0.25 * t, 0.6, 1.7 + 0.01 * t, 0.7;
  const auto v = velocities(track);
  REQUIRE(v.cols() == 3);
  CHECK(v.col(1) == (track.col(2) - track.col(1)));
  const auto back = integrate(track.col(0), v);
  CHECK((back - track.rightCols(3)).cwiseAbs().maxCoeff() < 1e-15);
  CHECK_THROWS_AS(velocities(track.leftCols(1)), Error);
}

TEST_CASE("the reference clamp: x and y to [-100, 100], accumulated unclamped") {
  Eigen::Matrix<double, 6, 1> last;
  last << 99.0, -99.5, 150.0, 0.6, 1.7, 0.7;
  Eigen::Matrix<double, 6, Eigen::Dynamic> v = Eigen::Matrix<double, 6, Eigen::Dynamic>::Zero(6, 3);
  v.row(0) << 2.0, -2.5, -1.0;  // x: 101 -> 98.5 -> 97.5 (the clamp does not feed back)
  v.row(1) << -1.0, 0.0, 0.0;
  v.row(2) << 10.0, 0.0, 0.0;
  const auto p = integrate(last, v, PositionClamp::Reference3D);
  CHECK(p(0, 0) == 100.0);
  CHECK(p(0, 1) == 98.5);
  CHECK(p(0, 2) == 97.5);
  CHECK(p(1, 0) == -100.0);
  CHECK(p(2, 0) == 160.0);  // z is not clamped
  CHECK(integrate(last, v)(0, 0) == 101.0);
  Eigen::Vector4d box2(2000, -5, 10, 20);
  clampPosition(box2, PositionClamp::Image2D);
  CHECK(box2 == Eigen::Vector4d(1920, 0, 10, 20));
}
