# cmake -DINPUT=<file> -DOUTPUT=<file.cpp> -DNAMESPACE=<ns> -DSYMBOL=<name> -P embed_text.cmake
# Writes a C++ source defining `std::string_view <ns>::<name>()` that returns
# the input file's bytes. The text is written as raw string literals of at
# most 16 KB each (the file must not contain the delimiter), joined once at
# first use (the split counts bytes: keep the document ASCII, JSON escapes
# anything else as \\uXXXX): compilers need only support literals of 64 KB (clang's
# -Woverlength-strings), and the document is larger.
file(READ "${INPUT}" text)
set(delimiter "efeplan_embedded")
string(FIND "${text}" ")${delimiter}\"" clash)
if(NOT clash EQUAL -1)
  message(FATAL_ERROR "${INPUT} contains the raw string delimiter")
endif()
string(LENGTH "${text}" length)
set(chunk 16000)
set(parts "")
set(offset 0)
while(offset LESS length)
  string(SUBSTRING "${text}" ${offset} ${chunk} piece)
  string(APPEND parts "      R\"${delimiter}(${piece})${delimiter}\",\n")
  math(EXPR offset "${offset} + ${chunk}")
endwhile()
file(WRITE "${OUTPUT}.tmp"
  "// Generated from ${INPUT} by cmake/embed_text.cmake; do not edit.\n"
  "#include <string>\n#include <string_view>\n\n"
  "namespace ${NAMESPACE} {\n"
  "std::string_view ${SYMBOL}();\n"
  "std::string_view ${SYMBOL}() {\n"
  "  static const std::string text = [] {\n"
  "    static constexpr std::string_view parts[] = {\n${parts}      \"\"};\n"
  "    std::string joined;\n"
  "    for (std::string_view p : parts) joined += p;\n"
  "    return joined;\n"
  "  }();\n"
  "  return text;\n"
  "}\n"
  "}  // namespace ${NAMESPACE}\n")
file(COPY_FILE "${OUTPUT}.tmp" "${OUTPUT}" ONLY_IF_DIFFERENT)
file(REMOVE "${OUTPUT}.tmp")
