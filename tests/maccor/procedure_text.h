#pragma once
// Maccor procedure files written in tests, as the editor writes them (CRLF,
// padded fields, entities for < and >), a step at a time, and read back.

#include <fmt/format.h>

#include <stdexcept>
#include <string>

#include "maccor/procedure_file.h"

namespace hilstand::maccor {

// A procedure file as the editor writes it, around `steps` (the <TestStep>s).
inline std::string procedure(const std::string& steps) {
  return "<?xml version=\"1.0\" encoding=\"UTF-8\"?>\r\n"
         "<?maccor-application progid=\"Maccor Procedure File\"?>\r\n"
         "<MaccorTestProcedure>\r\n"
         "  <header>\r\n"
         "    <BuildTestVersion><major>1</major><minor>5</minor><release>7006</release><build>32043</build>"
         "</BuildTestVersion>\r\n"
         "    <FileFormatVersion><BTVersion>11</BTVersion></FileFormatVersion>\r\n"
         "    <ProcDesc><desc>ours</desc></ProcDesc>\r\n"
         "  </header>\r\n"
         "  <ProcSteps>\r\n" +
         steps + "  </ProcSteps>\r\n</MaccorTestProcedure>\r\n";
}

inline std::string end_entry(const std::string& type, const std::string& op, const std::string& step,
                      const std::string& value) {
  return fmt::format(
      "<EndEntry><EndType>{}</EndType><SpecialType> </SpecialType><Oper>{}</Oper><Step>{}</Step>"
      "<Value>{}</Value></EndEntry>",
      type, op, step, value);
}

inline std::string step(const std::string& type, const std::string& mode, const std::string& value, const std::string& ends,
                 const std::string& limits = "", const std::string& reports = "") {
  return fmt::format(
      "    <TestStep>\r\n      <StepType>{}</StepType>\r\n      <StepMode>{}</StepMode>\r\n"
      "      <StepValue>{}</StepValue>\r\n      {}\r\n      {}\r\n      {}\r\n"
      "      <Range>4</Range><Option1>N</Option1><Option2>N</Option2><Option3>N</Option3><StepNote></StepNote>\r\n"
      "    </TestStep>\r\n",
      type, mode, value, limits.empty() ? "<Limits/>" : "<Limits>" + limits + "</Limits>",
      ends.empty() ? "<Ends/>" : "<Ends>" + ends + "</Ends>",
      reports.empty() ? "<Reports/>" : "<Reports>" + reports + "</Reports>");
}

// The procedure of `steps`, read; a test that writes a bad one fails here.
inline ProcedureFile read(const std::string& steps) {
  ReadProcedure r = parse_procedure("p.000", procedure(steps));
  if (!r.ok()) throw std::runtime_error(r.problems.front().format());
  return *r.procedure;
}

}  // namespace hilstand::maccor
