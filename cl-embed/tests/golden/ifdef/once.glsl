#pragma once
const int ONCE = 1;
