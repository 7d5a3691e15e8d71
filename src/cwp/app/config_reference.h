#pragma once
#include <iosfwd>

namespace cwp {

/// `cwp config-reference`: the documentation table of every declared
/// configuration section, as Markdown on `out` (docs/config-reference.md).
int RunConfigReferenceCommand(std::ostream& out);

}  // namespace cwp
