// Numbers as text for the files the project writes (results, cost models, timelines).
#pragma once

#include <string>

namespace sortlast {

// The shortest decimal text that reads back as the same double ("3.1", not
// "3.1000000000000001"), so that a save/load round trip is exact; "nan", "inf" or "-inf" for
// the values that have no decimal form (a NaN's sign is dropped).
std::string shortest_text(double v);

}  // namespace sortlast
