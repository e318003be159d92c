#pragma once
const float ONCE = 1.0;
