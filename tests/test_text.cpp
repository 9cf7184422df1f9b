// core/text.hpp: UTF-8 to Latin-1 for Tango's clients. The expected bytes are ISO 8859-1's code points.

#include <gtest/gtest.h>

#include <string>

#include "dishmotion/core/text.hpp"

using dishmotion::to_latin1;

TEST(Latin1, CodePointsBelow256AreTheirByte) {
  EXPECT_EQ(to_latin1("plain ASCII 0-9 {}"), "plain ASCII 0-9 {}");
  EXPECT_EQ(to_latin1("45\xC2\xB0"), "45\xB0");                 // °
  EXPECT_EQ(to_latin1("\xC2\xB5m \xC2\xB1 \xC3\x97 \xC2\xB2"), "\xB5m \xB1 \xD7 \xB2");  // µ ± × ²
  EXPECT_EQ(to_latin1("\xC3\xA9\xC3\xBF"), "\xE9\xFF");           // é ÿ
}

TEST(Latin1, TheServicesSymbolsBeyondItAreSpeltOut) {
  EXPECT_EQ(to_latin1("ZP \xE2\x89\xA5 \xE2\x88\x92" "5 mm"), "ZP >= -5 mm");   // ≥ −
  EXPECT_EQ(to_latin1("a \xE2\x89\xA4 b \xE2\x86\x92 c\xE2\x80\xA6"), "a <= b -> c...");  // ≤ → …
  EXPECT_EQ(to_latin1("\xCE\xB8x"), "thetax");                    // θ
  EXPECT_EQ(to_latin1("1\xE2\x80\x93" "2"), "1-2");               // –
}

TEST(Latin1, OthersAndMalformedBytesAreAQuestionMarkEach) {
  EXPECT_EQ(to_latin1("\xE2\x82\xAC"), "?");                     // € : one code point, one '?'
  EXPECT_EQ(to_latin1("\xF0\x9F\x93\xA1!"), "?!");                // a 4-byte code point
  EXPECT_EQ(to_latin1("a\x80" "b"), "a?b");                       // a stray continuation byte
  EXPECT_EQ(to_latin1("c\xC3"), "c?");                            // truncated at the end
  EXPECT_EQ(to_latin1(""), "");
}
