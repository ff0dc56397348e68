// Agent checkpoints on arbitrary bytes: the checkpoint codec (core/util/checkpoint_codec.h) and
// TdAgent::RestoreState. Input: a byte choosing the agent kind (fuzz_agents.h), a byte choosing
// how the rest is used, then the bytes. Mode 0 restores them as they are (the seal must refuse
// damage); mode 1 reseals them first (their size and checksum put in place, as a writer with
// the damage would have), so that the parser behind the seal is reached; mode 2 reads them as
// a sequence of codec values directed by the first bytes. A restore must either fail leaving
// the agent as it was (its SaveState unchanged) or succeed with a state that saves and restores
// to the same bytes and on which the agent can act and learn. Any other outcome aborts.
#include <cmath>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "absl/strings/string_view.h"
#include "core/rl/td_agent.h"
#include "core/util/checkpoint_codec.h"
#include "tests/fuzz/fuzz_agents.h"
#include "tests/fuzz/fuzz_input.h"

namespace dynamem::fuzz {
namespace {

constexpr size_t kSizeAt = 12;  // td_agent.cc: magic (8) | version (u32) | size (u64)
constexpr size_t kHeader = 20;

std::string Save(const TdAgent& agent) {
  std::string bytes;
  if (!agent.SaveState(&bytes).ok()) Fail("SaveState failed");
  return bytes;
}

// `body` with the size field and the trailing checksum of td_agent.cc's layout put in place.
std::string Reseal(absl::string_view body) {
  std::string bytes(body);
  if (bytes.size() < kHeader) bytes.resize(kHeader, '\0');
  std::string size;
  CheckpointWriter(&size).PutU64(bytes.size() + 8);
  bytes.replace(kSizeAt, 8, size);
  CheckpointWriter(&bytes).PutU64(Fingerprint64(bytes));
  return bytes;
}

// A few steps of a trial and a LearnTransition on the restored state: nothing may crash.
void Exercise(TdAgent& agent) {
  std::vector<double> state = {0.3, -1.0};
  absl::StatusOr<int> action = agent.Start(state);
  if (!action.ok()) Fail("Start failed after a restore");
  for (int i = 0; i < 3; ++i) {
    state = {state[0] + 0.1, state[1] - 0.2};
    action = agent.Step(-1.0, state);
    if (!action.ok()) Fail("Step failed after a restore");
  }
  if (!agent.End(-1.0, state, false).ok()) Fail("End failed after a restore");
  if (!agent.LearnTransition(state, 0, -0.5, {0.0, 0.0}, true).ok()) {
    Fail("LearnTransition failed after a restore");
  }
}

void RestoreAgent(AgentKind kind, absl::string_view bytes) {
  std::unique_ptr<TdAgent> agent = MakeFuzzAgent(kind);
  const std::string before = Save(*agent);
  if (!agent->RestoreState(bytes).ok()) {
    if (Save(*agent) != before) Fail("a refused checkpoint changed the agent");
    return;
  }
  const std::string saved = Save(*agent);
  std::unique_ptr<TdAgent> copy = MakeFuzzAgent(kind);
  if (!copy->RestoreState(saved).ok()) Fail("a restored state does not restore again");
  if (Save(*copy) != saved) Fail("a restored state saves as other bytes");
  Exercise(*agent);
}

// Reads one value and, when that succeeds, writes it again.
template <typename T>
absl::Status ReadBack(CheckpointReader& reader,
                      absl::Status (CheckpointReader::*read)(absl::string_view, T*),
                      void (CheckpointWriter::*put)(T), CheckpointWriter& writer) {
  T value{};
  absl::Status s = (reader.*read)("value", &value);
  if (s.ok()) (writer.*put)(value);
  return s;
}

// Reads codec values as the directing bytes say; each value read and written again must give
// back exactly the bytes it was read from, and a failed read must consume nothing.
void ReadValues(FuzzInput& in) {
  const int n = in.Byte() % 32;
  std::vector<uint8_t> kinds(n);
  for (uint8_t& k : kinds) k = in.Byte() % 5;
  const absl::string_view bytes = in.Rest();
  CheckpointReader reader(bytes);
  for (uint8_t k : kinds) {
    const size_t at = bytes.size() - reader.remaining();
    std::string written;
    CheckpointWriter writer(&written);
    absl::Status s;
    switch (k) {
      case 0:
        s = ReadBack<uint32_t>(reader, &CheckpointReader::ReadU32, &CheckpointWriter::PutU32,
                               writer);
        break;
      case 1:
        s = ReadBack<uint64_t>(reader, &CheckpointReader::ReadU64, &CheckpointWriter::PutU64,
                               writer);
        break;
      case 2:
        s = ReadBack<int64_t>(reader, &CheckpointReader::ReadI64, &CheckpointWriter::PutI64,
                              writer);
        break;
      case 3:
        s = ReadBack<double>(reader, &CheckpointReader::ReadDouble, &CheckpointWriter::PutDouble,
                             writer);
        break;
      default:
        s = ReadBack<absl::string_view>(reader, &CheckpointReader::ReadBytes,
                                        &CheckpointWriter::PutBytes, writer);
    }
    const size_t consumed = bytes.size() - reader.remaining() - at;
    if (!s.ok()) {
      if (!absl::IsDataLoss(s) || consumed != 0) Fail("a failed read consumed bytes");
      continue;
    }
    if (bytes.substr(at, consumed) != written) Fail("a value does not write back as read");
  }
  if (reader.ExpectEnd("values").ok() != (reader.remaining() == 0)) Fail("ExpectEnd is wrong");
}

}  // namespace
}  // namespace dynamem::fuzz

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace dynamem;
  fuzz::FuzzInput in(data, size);
  const AgentKind kind = fuzz::kFuzzAgentKinds[in.Byte() % fuzz::kNumFuzzAgentKinds];
  switch (in.Byte() % 3) {
    case 0:
      fuzz::RestoreAgent(kind, in.Rest());
      break;
    case 1:
      fuzz::RestoreAgent(kind, fuzz::Reseal(in.Rest()));
      break;
    default:
      fuzz::ReadValues(in);
  }
  return 0;
}
