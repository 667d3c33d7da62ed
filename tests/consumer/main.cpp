// Loads a weights file, predicts its self-test input and checks it, and scores the
// prediction against itself: exits 0 when the library, found as a package or a
// subdirectory, header-only or compiled, works.
#include <bboxpred/metrics.hpp>
#include <bboxpred/pvlstm.hpp>

#include <iostream>
#include <string>

// Compiled mode keeps the JSON parser out of its users' translation units.
#if defined(BBOXPRED_COMPILED) && defined(INCLUDE_NLOHMANN_JSON_HPP_)
#error "compiled mode included <nlohmann/json.hpp>"
#endif

int main(int argc, char** argv) {
  if (argc != 2) return 2;
  const auto model = bboxpred::PVLSTM<float>::load(argv[1]);
  const bboxpred::SelfTest& st = *model.selfTest();
  const auto p = model.predict(st.observed.cast<float>(), st.observe);
  const double err = (p.boxes.cast<double>() - st.predicted).cwiseAbs().maxCoeff();
  const bboxpred::Metrics m = bboxpred::evaluate(p, p.boxes, st.horizon);
#ifdef BBOXPRED_COMPILED
  std::cout << "consumer (compiled mode)";
#else
  std::cout << "consumer (header-only)";
#endif
  // The model's kernel is the one kernelInfo() names here: one choice for the program.
  const bboxpred::KernelInfo k = bboxpred::kernelInfo(model.config().kernel);
  std::cout << ": max box error " << err << ", " << model.kernel().name << " kernel, ADE against itself " << m.ade
            << "\n";
  return err < 1e-3 && m.ade == 0 && std::string(k.name) == model.kernel().name ? 0 : 1;
}
