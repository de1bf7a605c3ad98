#include "sprintblur/grouping.hpp"
