// bboxpred predict: future boxes for every row of a tracks CSV.
#include "cli.hpp"

#include <iostream>
#include <thread>

namespace bboxpred::cli {
namespace {

struct Rows {
  std::vector<std::string> boxes, attributes;
};

template <typename Scalar>
void predictRange(const PVLSTM<Scalar>& model, const std::vector<TrackBatch<Scalar>>& tracks, std::size_t begin,
                  std::size_t end, Eigen::Index batch, Rows& rows) {
  auto ws = model.makeWorkspace(batch);
  Prediction<Scalar> out;
  TrackBatch<Scalar> obs;
  const Eigen::Index horizon = model.config().horizon;
  for (std::size_t r = begin; r < end;) {
    // A batch is a run of consecutive rows of the same length.
    const Eigen::Index T = tracks[r].cols();
    std::size_t e = r;
    while (e < end && e - r < std::size_t(batch) && tracks[e].cols() == T) ++e;
    const Eigen::Index n = Eigen::Index(e - r);
    obs.resize(6, n * T);
    for (Eigen::Index j = 0; j < n; ++j) obs.middleCols(j * T, T) = tracks[r + j];
    model.predict(obs, T, horizon, ws, out);
    for (Eigen::Index j = 0; j < n; ++j) {
      std::string& b = rows.boxes[r + j];
      appendNestedList(b, out.boxes.middleCols(j * horizon, horizon));
      if (out.attributes.size()) appendNestedList(rows.attributes[r + j], out.attributes.middleCols(j * horizon, horizon));
    }
    r = e;
  }
}

template <typename Scalar>
int predictAs(const Args& a) {
  const std::string input = a.require("--input"), output = a.require("--output");
  const auto model = PVLSTM<Scalar>::load(a.require("--weights"), loadOptions(a));
  const CsvTable table = readCsv(input);
  const auto tracks = readTracks<Scalar>(table, "bounding_box", 2);
  const Eigen::Index batch = a.positive("--batch", 64);
  const std::size_t threads = std::size_t(a.positive("--threads", 1));
  Rows rows;
  rows.boxes.resize(tracks.size());
  rows.attributes.resize(tracks.size());
  std::vector<std::thread> pool;
  std::vector<std::exception_ptr> errors(threads);
  const std::size_t per = (tracks.size() + threads - 1) / threads;
  for (std::size_t t = 0; t < threads; ++t)
    pool.emplace_back([&, t] {
      try {
        predictRange(model, tracks, std::min(tracks.size(), t * per), std::min(tracks.size(), (t + 1) * per), batch, rows);
      } catch (...) {
        errors[t] = std::current_exception();
      }
    });
  for (auto& th : pool) th.join();
  for (auto& e : errors)
    if (e) std::rethrow_exception(e);

  const bool attribute = model.config().attribute();
  std::string csv = attribute ? "row,predicted_bounding_box,predicted_attribute\n" : "row,predicted_bounding_box\n";
  for (std::size_t r = 0; r < tracks.size(); ++r) {
    csv += std::to_string(r);
    csv += ',';
    appendCsvField(csv, rows.boxes[r]);
    if (attribute) {
      csv += ',';
      appendCsvField(csv, rows.attributes[r]);
    }
    csv += '\n';
  }
  writeFileAtomic(output, csv);
  std::cerr << "bboxpred predict: " << tracks.size() << " tracks, horizon " << model.config().horizon << ", task "
            << taskName(model.config().task) << " -> " << output << "\n";
  return 0;
}

}  // namespace

int runPredict(int argc, char** argv) {
  const Args a(argc, argv, {"--weights", "--input", "--output", "--task", "--horizon", "--batch", "--threads"},
               {"--double", "--bf16"});
  return a.flag("--double") ? predictAs<double>(a) : predictAs<float>(a);
}

}  // namespace bboxpred::cli
