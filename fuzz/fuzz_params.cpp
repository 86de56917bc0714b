// libFuzzer target: pipeline parameter assignments (`--set name=value`), then the Pipeline's check.
#include <cstddef>
#include <cstdint>
#include <string>

#include <surfront/core/error.h>
#include <surfront/kernels/pipeline.h>

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  surfront::PipelineParams params;
  std::string text(reinterpret_cast<const char*>(data), size);
  // Several assignments separated by newlines, as repeated --set options.
  std::size_t pos = 0;
  while (pos <= text.size()) {
    const std::size_t nl = std::min(text.find('\n', pos), text.size());
    try {
      surfront::setPipelineParam(params, text.substr(pos, nl - pos));
    } catch (const surfront::ParameterError&) {
    }
    pos = nl + 1;
  }
  // Whatever setPipelineParam accepted must pass the Pipeline's validation.
  try {
    const surfront::Pipeline pipeline(params);
  } catch (const surfront::ParameterError&) {
    __builtin_trap();
  }
  return 0;
}
