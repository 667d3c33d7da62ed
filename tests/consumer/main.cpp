// Loads a weights file, predicts its self-test input and checks it: exits 0 when the
// library, found as a package or a subdirectory, works.
#include <bboxpred/metrics.hpp>
#include <bboxpred/pvlstm.hpp>

#include <iostream>

int main(int argc, char** argv) {
  if (argc != 2) return 2;
  const auto model = bboxpred::PVLSTM<float>::load(argv[1]);
  const bboxpred::SelfTest& st = *model.selfTest();
  const auto p = model.predict(st.observed.cast<float>(), st.observe);
  const double err = (p.boxes.cast<double>() - st.predicted).cwiseAbs().maxCoeff();
  std::cout << "consumer: max box error " << err << "\n";
  return err < 1e-3 ? 0 : 1;
}
